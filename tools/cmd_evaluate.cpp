#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>
#include <set>

#include "commands.hpp"
#include "labelled_set.hpp"
#include "live_options.hpp"
#include "resources.hpp"
#include "learn/evaluation.hpp"

namespace kinespec::tools {

const std::string kEvaluateUsage =
    std::string(
        R"(usage: kinespec evaluate DIR [--model MODEL | --cv take|subject [training options]]
                        [--no-alt] [--profile FILE] [--json] [--windows FILE.csv]

Streams every clip of DIR (and its alternates DIR/alt/<source>/<category>/, unless --no-alt)
through exactly the node's pipeline and labelling (no sockets) and scores the labels the node
would publish against each clip's category:
  recall        per category, the fraction of its labelled windows (at least --min-fill full)
                whose published (smoothed) label is the category; 'raw' the same for the
                per-window label before smoothing
  balanced      the mean of the per-category recalls (balanced accuracy)
  clip majority the fraction of clips whose most frequent published label is their category
  changes/min   changes of the published label per minute of labelled windows
and prints the confusion matrix (rows: true category, columns: published label).

  --model MODEL     score this model (its settings are used; default the one the node uses
                    without --model, the shipped one). Clips it was trained on are counted and
                    named: their figures are not generalisation
  --cv take         leave-one-take-out cross-validation of `kinespec train`: for each take
                    (clip name without extension, e.g. 35_01) a model is trained on every other
                    take and scores every copy of the held-out take (primary and alternates)
  --cv subject      leave-one-subject-out (subject = the take's prefix before '_'), for the
                    categories that have more than one subject
  --json            one JSON object: the figures, the confusion matrix and every window's true
                    and published label
  --windows FILE    also write every labelled window's embedding as CSV (for own analysis)
)") +
    kNoAltHelp + kProfileFileHelp + R"(
training options (with --cv; the defaults of `kinespec train`):
)" + kPipelineHelp +
    kTrainHelp;

namespace {
using nlohmann::json;

/// --windows: every labelled window's embedding, one CSV row each.
void write_windows_csv(const std::string& path, const std::vector<learn::LabelledWindows>& clips,
                       double min_fill) {
  std::ofstream out(path);
  if (!out) throw std::runtime_error(path + ": cannot write");
  out << "clip,category,take,subject,frame,fill,mean_speed";
  for (std::size_t d = 0; d < dsp::kEmbeddingDims; ++d) out << ",e" << d;
  out << "\n";
  out.precision(17);
  for (const auto& c : clips)
    for (const auto& w : c.windows) {
      if (!learn::full_enough(w.fill, min_fill)) continue;
      out << c.name << "," << c.category << "," << c.take << "," << c.subject << "," << w.frame
          << "," << w.fill << "," << w.mean_speed;
      for (double x : w.embedding) out << "," << x;
      out << "\n";
    }
  if (!out) throw std::runtime_error(path + ": cannot write");
}

json scores_json(const std::string& how, const learn::Scores& s,
                 const std::vector<learn::ClipResult>& results, int hop_frames) {
  json j;
  j["evaluation"] = how;
  j["balanced_accuracy"] = s.balanced;
  j["balanced_accuracy_raw"] = s.balanced_raw;
  j["clip_majority_accuracy"] = s.clip_majority;
  j["label_changes_per_minute"] = s.changes_per_minute;
  j["labelled_minutes"] = s.labelled_s / 60.0;
  j["clips_trained_on"] = s.clips_trained_on;
  j["categories"] = s.categories;
  j["columns"] = s.columns;
  j["confusion"] = s.confusion;
  json per = json::object();
  for (std::size_t t = 0; t < s.categories.size(); ++t)
    per[s.categories[t]] = {{"windows", s.windows[t]},
                            {"recall", s.recall(t)},
                            {"recall_raw", s.recall_raw(t)},
                            {"clips", s.clips[t]},
                            {"clips_right", s.clips_right[t]}};
  j["per_category"] = per;
  json cl = json::array();
  for (const auto& r : results)
    cl.push_back({{"clip", r.name},
                  {"category", r.category},
                  {"trained_on", r.trained_on},
                  {"labelled_s", r.labelled_s},
                  {"rate_hz", r.rate_hz},
                  {"first_frame", r.first_frame},
                  {"hop_frames", hop_frames},
                  {"changes", r.changes},
                  {"raw", r.raw},
                  {"label", r.label}});
  j["clips"] = cl;
  return j;
}

void print_scores(const std::string& how, const learn::Scores& s, std::size_t clips) {
  std::printf("evaluation: %s, %zu clips, %.1f labelled minutes\n", how.c_str(), clips,
              s.labelled_s / 60.0);
  if (s.clips_trained_on)
    std::printf(
        "NOTE: %zu of these clips trained the model: their figures are not "
        "generalisation (use --cv take)\n",
        s.clips_trained_on);
  std::printf("\n%-12s %8s %8s %8s %7s\n", "category", "windows", "recall", "raw", "clips");
  std::size_t all = 0, right = 0;
  for (std::size_t t = 0; t < s.categories.size(); ++t) {
    std::printf("%-12s %8zu %7.1f%% %7.1f%% %3zu/%-3zu\n", s.categories[t].c_str(), s.windows[t],
                100.0 * s.recall(t), 100.0 * s.recall_raw(t), s.clips_right[t], s.clips[t]);
    all += s.clips[t];
    right += s.clips_right[t];
  }
  std::printf(
      "\nbalanced accuracy %.1f%% (raw %.1f%%), clip majority %.1f%% (%zu/%zu), %.2f label "
      "changes per minute\n",
      100 * s.balanced, 100 * s.balanced_raw, 100 * s.clip_majority, right, all,
      s.changes_per_minute);
  std::printf("\nconfusion (rows: true, columns: published label, windows)\n%-12s", "");
  for (const auto& c : s.columns) std::printf(" %10.10s", c.c_str());
  std::printf("\n");
  for (std::size_t t = 0; t < s.categories.size(); ++t) {
    std::printf("%-12s", s.categories[t].c_str());
    for (std::size_t c = 0; c < s.columns.size(); ++c) std::printf(" %10zu", s.confusion[t][c]);
    std::printf("\n");
  }
}

}  // namespace

int cmd_evaluate(cli::Args& args) {
  const auto cv = args.value("cv");
  std::optional<std::string> model_path = args.value("model");
  if (!model_path && !cv) model_path = default_model_path();  // what the node labels with
  const bool as_json = args.flag("json");
  const auto windows_csv = args.value("windows");
  if (model_path && cv) throw cli::UsageError("give either --model MODEL or --cv take|subject");
  if (cv && *cv != "take" && *cv != "subject")
    throw cli::UsageError("--cv is '" + *cv + "'; expected take or subject");
  std::optional<learn::Model> fixed;
  learn::ModelOptions opts;
  bool chosen = true;
  if (model_path) {
    fixed = learn::Model::load(*model_path);
    opts.settings = fixed->settings;
  } else {
    opts = parse_train_options(args, &chosen);
  }
  const auto set = parse_clip_set_options(args, fixed ? nullptr : &opts);
  const auto dirs = args.positionals();
  if (dirs.size() != 1) throw cli::UsageError("expected one DIR");

  // only the parts the model reads, but all of them for --windows (the CSV has every dimension)
  const dsp::PartMask parts = windows_csv ? dsp::PartMask{}
                              : fixed     ? fixed->needed_parts()
                                          : parts_to_stream(opts, chosen);
  const auto clips = stream_clip_set(dirs[0], set, opts.settings, "evaluate", parts);
  if (clips.empty()) throw std::runtime_error(dirs[0] + ": no clip could be read");
  if (!fixed) decide_options(opts, chosen, clips, "evaluate");

  if (windows_csv) write_windows_csv(*windows_csv, clips, opts.settings.min_fill);

  // Each fold's model labels its held-out clips (a given model: one fold, every clip).
  std::vector<learn::Fold> folds;
  try {
    folds = learn::make_folds(clips, !cv             ? learn::HoldOut::nothing
                                      : *cv == "take" ? learn::HoldOut::take
                                                      : learn::HoldOut::subject);
  } catch (const std::exception& e) {
    throw std::runtime_error(dirs[0] + ": " + e.what());
  }
  std::vector<learn::ClipResult> results;
  for (std::size_t fi = 0; fi < folds.size(); ++fi) {
    const learn::Fold& f = folds[fi];
    learn::Model trained;
    if (!fixed) {
      std::vector<const learn::LabelledWindows*> train_set;
      for (std::size_t i : f.train) train_set.push_back(&clips[i]);
      try {
        trained = learn::train_model(train_set, opts);
      } catch (const std::exception& e) {
        throw std::runtime_error("fold holding out " + clips[f.test[0]].take + ": " + e.what());
      }
      if (!as_json && isatty(2))
        std::fprintf(stderr, "\rkinespec evaluate: fold %zu of %zu", fi + 1, folds.size());
    }
    for (std::size_t i : f.test)
      if (clips[i].tempo == 1.0)  // a --tempo copy trains, it is not scored
        results.push_back(learn::score_clip(fixed ? *fixed : trained, clips[i]));
  }
  if (!fixed && !as_json && isatty(2)) std::fprintf(stderr, "\n");

  const learn::Scores sc = learn::score(results);
  const std::string how = fixed ? "model " + *model_path : "leave-one-" + *cv + "-out";
  if (as_json)
    std::cout << scores_json(how, sc, results, opts.settings.hop_frames).dump() << "\n";
  else
    print_scores(how, sc, results.size());
  return 0;
}

}  // namespace kinespec::tools
