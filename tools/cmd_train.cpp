#include <cstdio>
#include <iostream>
#include <map>

#include "clip_set.hpp"
#include "commands.hpp"
#include "mocap/feature_input.hpp"
#include "node_options.hpp"
#include "stream/model.hpp"

namespace kinespec::tools {

namespace {
const std::string kHelp =
    std::string(
        R"(usage: kinespec train DIR -o MODEL [pipeline options] [--unknown-factor F] [--still-speed V]

Learns the node's category model from labelled clips DIR/<category>/<clip>.<bvh|amc> (frame
rates from DIR/MANIFEST.tsv where listed). Every clip is streamed through exactly the pipeline
the node runs (same filter, window, hop, weights); every update whose window is at least
--min-fill full gives a point (q1, qc). A category's centroid is the mean of its clips' mean
points (each clip counts once, however long), its spread the RMS distance of all its points to
the centroid. MODEL (JSON) records the settings, the clips and this command line; the node
refuses a model whose settings differ from its own.

)") +
    kPipelineHelp +
    R"(  --unknown-factor F   label 'unknown' beyond F x spread of the nearest category (default 3)
  --still-speed V      label 'still' below a mean speed of V body heights/s (default 0.05)
  --min-spread S       spreads below S count as S for 'unknown' (default 0.05)
)";
}  // namespace

int cmd_train(cli::Args& args) {
  if (args.help()) {
    std::cout << kHelp;
    return 0;
  }
  std::string cmdline = "kinespec train";
  {
    // the exact command line, for the model file
    cli::Args copy = args;
    for (const auto& t : copy.positionals_raw()) cmdline += " " + t;
  }
  args.alias("-o", "output");
  const std::string out = args.required("output");
  stream::Model model;
  model.unknown_factor = args.number_or("unknown-factor", model.unknown_factor);
  model.still_speed = args.number_or("still-speed", model.still_speed);
  model.min_spread = args.number_or("min-spread", model.min_spread);
  model.settings = parse_pipeline(args);
  const auto dirs = args.positionals();
  if (dirs.size() != 1) throw cli::UsageError("expected one DIR");
  const auto clips = list_clips(dirs[0]);

  std::map<std::string, int> cat_index;
  std::vector<std::string> names;
  for (const auto& c : clips)
    if (cat_index.emplace(c.category, int(names.size())).second) names.push_back(c.category);
  struct ClipPoints {
    int cat;
    std::vector<Eigen::Vector2d> pts;
  };
  std::vector<ClipPoints> per_clip;
  stream::AnalyzerCache analyzers(model.settings.weights);
  for (const auto& c : clips) {
    try {
      const auto lc = mocap::load_clip(c.path, c.rate_hz);
      stream::PerformerPipeline pipe(model.settings, lc.clip.rate_hz(),
                                     mocap::neutral_height(lc.clip.skeleton), lc.profile,
                                     analyzers);
      ClipPoints cp{cat_index.at(c.category), {}};
      mocap::Pose pose;
      std::vector<float> xyz;
      std::array<float, 4> quat{};
      for (std::size_t f = 0; f < lc.clip.frames; ++f) {
        mocap::world_frame(lc.clip, f, pose, xyz, quat);
        const auto o = pipe.push(xyz, quat.data());
        if (o.update && o.fill + 1e-12 >= model.settings.min_fill && std::isfinite(o.features.q1) &&
            std::isfinite(o.features.qc))
          cp.pts.emplace_back(o.features.q1, o.features.qc);
      }
      if (cp.pts.empty()) {
        std::fprintf(stderr,
                     "kinespec train: %s: skipped: too short for a %.0f%% full %.2f s window\n",
                     c.name.c_str(), 100 * model.settings.min_fill, model.settings.window_s);
        continue;
      }
      per_clip.push_back(std::move(cp));
      model.clips.push_back(c.name);
    } catch (const std::exception& e) {
      std::fprintf(stderr, "kinespec train: %s: skipped: %s\n", c.name.c_str(), e.what());
    }
  }
  for (std::size_t k = 0; k < names.size(); ++k) {
    dsp::Category cat;
    cat.name = names[k];
    std::size_t nclips = 0;
    for (const auto& cp : per_clip) {
      if (cp.cat != int(k)) continue;
      Eigen::Vector2d m = Eigen::Vector2d::Zero();
      for (const auto& p : cp.pts) m += p;
      cat.centroid += m / double(cp.pts.size());
      ++nclips;
    }
    if (nclips == 0) {
      std::fprintf(stderr, "kinespec train: category %s has no usable clip; left out\n",
                   cat.name.c_str());
      continue;
    }
    cat.centroid /= double(nclips);
    double ss = 0;
    for (const auto& cp : per_clip) {
      if (cp.cat != int(k)) continue;
      for (const auto& p : cp.pts) ss += (p - cat.centroid).squaredNorm();
      cat.count += cp.pts.size();
    }
    cat.spread = std::sqrt(ss / double(cat.count));
    model.categories.push_back(cat);
  }
  if (model.categories.empty()) throw std::runtime_error("no category could be trained");
  model.trained_with = cmdline;
  model.save(out);

  // How often the labelling rule gets the training windows right.
  const auto nc = model.classifier();
  std::printf("%-12s %6s %8s %10s %10s %8s %9s\n", "category", "clips", "points", "q1", "qc",
              "spread", "correct");
  std::vector<double> dist;
  for (const auto& cat : model.categories) {
    std::size_t clips_n = 0, right = 0, total = 0;
    const int k = cat_index.at(cat.name);
    for (const auto& cp : per_clip) {
      if (cp.cat != k) continue;
      ++clips_n;
      for (const auto& p : cp.pts) {
        stream::PipelineOutput o;
        o.features = {p.x(), p.y()};
        o.fill = 1;
        o.mean_speed = 1e9;  // the points are moving windows; 'still' is not judged here
        right += stream::label_point(model, nc, o, 0, dist) == cat.name;
        ++total;
      }
    }
    std::printf("%-12s %6zu %8zu %10.4f %10.4f %8.4f %8.1f%%\n", cat.name.c_str(), clips_n, total,
                cat.centroid.x(), cat.centroid.y(), cat.spread,
                total ? 100.0 * double(right) / double(total) : 0.0);
  }
  std::printf("model written to %s (%zu clips)\n", out.c_str(), model.clips.size());
  return 0;
}

}  // namespace kinespec::tools
