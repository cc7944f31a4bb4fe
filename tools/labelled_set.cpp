#include "labelled_set.hpp"

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <filesystem>

#include "learn/clip_set.hpp"
#include "learn/teaching.hpp"
#include "live_options.hpp"
#include "stream/text.hpp"

namespace kinespec::tools {

std::vector<learn::LabelledWindows> stream_clip_set(const std::string& dir,
                                                     const ClipSetOptions& options,
                                                     const learn::PipelineSettings& settings,
                                                     const char* who, dsp::PartMask parts) {
  namespace fs = std::filesystem;
  std::vector<learn::LabelledWindows> out;
  learn::AnalyzerCache analyzers(settings.weights);
  // recordings with their labelled ranges: DIR/NAME.kspec and DIR/NAME.ranges.tsv
  std::vector<fs::path> recordings;
  bool folders = false;
  if (fs::is_directory(dir))
    for (const auto& e : fs::directory_iterator(dir)) {
      folders |= e.is_directory();
      if (e.is_regular_file() && e.path().extension() == ".kspec") recordings.push_back(e.path());
    }
  std::sort(recordings.begin(), recordings.end());
  const auto clips = folders || recordings.empty() ? learn::list_clips(dir, options.alternates)
                                                   : std::vector<learn::LabelledClip>{};
  for (const auto& c : clips) {
    try {
      auto lc = mocap::load_clip(c.path, c.rate_hz, options.profile_file);
      learn::LabelledWindows lw{c.name, c.category, c.take, c.subject, lc.clip.rate_hz(), {}};
      lw.windows = learn::stream_clip(lc, settings, analyzers, parts);
      if (lc.clip.frames > 0) lw.proportions = learn::clip_proportions(lc);
      const auto proportions = lw.proportions;
      out.push_back(std::move(lw));
      // --tempo: the same frames at tempo x the clip's rate (the movement tempo x as fast)
      const double frame_time_s = lc.clip.frame_time_s;
      for (const double t : options.tempos) {
        lc.clip.frame_time_s = frame_time_s / t;
        char suffix[32];
        std::snprintf(suffix, sizeof suffix, "@tempo%g", t);
        learn::LabelledWindows aw{c.name + suffix, c.category,        c.take,
                                   c.subject,       lc.clip.rate_hz(), {}};
        aw.tempo = t;
        aw.proportions = proportions;
        aw.windows = learn::stream_clip(lc, settings, analyzers, parts);
        out.push_back(std::move(aw));
      }
    } catch (const std::exception& e) {
      std::fprintf(stderr, "kinespec %s: %s: skipped: %s\n", who,
                   stream::printable(c.name, 256).c_str(), stream::printable(e.what(), 1024).c_str());
    }
  }
  for (const auto& r : recordings) {
    fs::path ranges = r;
    ranges.replace_extension(".ranges.tsv");
    if (!fs::exists(ranges)) {
      std::fprintf(stderr, "kinespec %s: %s: not used: no %s beside it says what its ranges are\n",
                   who, r.string().c_str(), ranges.filename().string().c_str());
      continue;
    }
    for (auto& lw : learn::stream_recorded_ranges(r.string(), learn::read_ranges(ranges.string()),
                                                   settings, analyzers, parts))
      out.push_back(std::move(lw));
  }
  if (out.empty()) throw std::runtime_error(dir + ": no clip and no labelled range of a recording");
  return out;
}

const char* const kTrainHelp =
    "  --embedding LIST      parts of the label embedding, comma-separated, from features,\n"
    "                        posture_mean, posture_std, joint_speed, segment_dirs, travel,\n"
    "                        travel_dir, travel_spread, speed_shape, accel_shape,\n"
    "                        swing_shape, travel_pace, twist, tilt_swing (docs/labels.md, \"The\n"
    "                        label embedding\")\n"
    "                        (default: with at most 5 takes of each movement the few-shot\n"
    "                        options, said on stderr, docs/teaching.md; else\n"
    "                        features,posture_mean,joint_speed)\n"
    "  --part-weights LIST   weights of parts in the standardised space, e.g.\n"
    "                        swing_shape=0.3 (a part not named weighs 1; with LDA they act\n"
    "                        through the shrinkage: docs/teaching.md)\n"
    "                        (default: none)\n"
    "  --classifier C        lda (shrinkage LDA, then nearest centroid; default) | centroid\n"
    "                        (nearest centroid of the standardised embedding)\n"
    "  --shrinkage A         LDA shrinkage towards the identity, 0..1 (default 0.1)\n"
    "  --unknown-factor F    'unknown' beyond F x spread of the nearest category (default 3)\n"
    "  --still-speed V       'still' below a mean speed of V body heights/s (default 0.05)\n"
    "  --still-spread P      ... or below a posture spread of P body heights (default 0.002)\n"
    "  --min-spread S        spreads below S count as S for 'unknown' (default 0.05)\n"
    "  --false-unknown R     'unknown' beyond the distance that 1 - R of the windows of clips\n"
    "                        held out of their category fall within, calibrated at training\n"
    "                        (where a category has 2 clips or more); 0 = the --unknown-factor\n"
    "                        rule (default 0)\n"
    "  --tempo LIST          also learn from every clip played faster or slower, e.g.\n"
    "                        0.7,1.43: each clip again at 0.7 and 1.43 x its frame rate (the\n"
    "                        movement at 0.7 and 1.43 x its tempo), as a clip of its take\n"
    "                        named CLIP@tempo0.7 (evaluate --cv scores only the clips as\n"
    "                        recorded; the --false-unknown radius is calibrated on whole\n"
    "                        takes, copies together); factors in [0.25, 4] (default: none)\n"
    "  --smooth-s T          time constant of the label smoothing, s (default 1; 0 = none)\n"
    "  --lead L              evidence lead a new label needs, 0..1 (default 0.2)\n"
    "  --hold-s H            ... held for H s before the label changes (default 0.3)\n";

learn::ModelOptions parse_train_options(cli::Args& args, bool* chosen) {
  learn::ModelOptions o;
  o.settings = parse_pipeline(args);
  const auto embedding = args.value("embedding"), weights = args.value("part-weights");
  o.parts = dsp::parse_embedding_parts(embedding.value_or("features,posture_mean,joint_speed"));
  o.part_weights = dsp::parse_part_weights(weights.value_or(""));
  if (const auto part = dsp::unheld_weight(o.parts, o.part_weights))
    throw cli::UsageError("--part-weights weighs " + std::string(dsp::to_string(*part)) +
                          ", which --embedding does not list");
  const std::string c = args.value_or("classifier", "lda");
  if (c != "lda" && c != "centroid")
    throw cli::UsageError("--classifier is '" + c + "'; expected lda or centroid");
  o.lda = c == "lda";
  o.shrinkage = args.number_or("shrinkage", o.shrinkage);
  if (!(o.shrinkage >= 0 && o.shrinkage <= 1))
    throw cli::UsageError("--shrinkage must be in [0, 1]");
  o.unknown_factor = args.number_or("unknown-factor", o.unknown_factor);
  o.still_speed = args.number_or("still-speed", o.still_speed);
  o.still_spread = args.number_or("still-spread", o.still_spread);
  o.min_spread = args.number_or("min-spread", o.min_spread);
  const auto false_unknown = args.number("false-unknown");
  o.false_unknown = false_unknown.value_or(o.false_unknown);
  if (chosen) *chosen = embedding || weights || false_unknown;
  if (!(o.false_unknown >= 0 && o.false_unknown < 1))
    throw cli::UsageError("--false-unknown must be in [0, 1)");
  o.smoothing.time_constant_s = args.number_or("smooth-s", o.smoothing.time_constant_s);
  o.smoothing.lead = args.number_or("lead", o.smoothing.lead);
  o.smoothing.hold_s = args.number_or("hold-s", o.smoothing.hold_s);
  o.smoothing.validate();
  return o;
}

dsp::PartMask parts_to_stream(const learn::ModelOptions& o, bool chosen) {
  auto parts = o.parts;
  if (!chosen)
    for (const auto p : learn::few_shot_options(o.settings).parts) parts.push_back(p);
  return dsp::PartMask::of(parts);
}

void decide_options(learn::ModelOptions& o, bool chosen,
                    const std::vector<learn::LabelledWindows>& clips, const char* who) {
  if (chosen || !learn::use_few_shot_options_if_few(o, clips)) return;
  std::fprintf(stderr,
               "kinespec %s: %zu take(s) of a movement at most: few examples, so the few-shot "
               "options (docs/teaching.md): --embedding %s --part-weights %s --false-unknown %g\n",
               who, learn::most_takes_per_category(clips), dsp::to_string(o.parts).c_str(),
               dsp::to_string(o.part_weights).c_str(), o.false_unknown);
}

namespace {

std::vector<double> parse_tempos(cli::Args& args) {
  std::vector<double> out;
  const auto list = args.value("tempo");
  if (!list) return out;
  std::size_t begin = 0;
  while (begin <= list->size()) {
    const std::size_t end = std::min(list->find(',', begin), list->size());
    const std::string item = list->substr(begin, end - begin);
    char* stop = nullptr;
    const double t = std::strtod(item.c_str(), &stop);
    if (item.empty() || *stop != '\0' || !(t >= 0.25 && t <= 4) || t == 1.0 ||
        std::find(out.begin(), out.end(), t) != out.end())
      throw cli::UsageError("--tempo '" + *list + "': '" + item +
                            "' is not a factor in [0.25, 4] other than 1 and not given before");
    out.push_back(t);
    begin = end + 1;
  }
  return out;
}

}  // namespace

ClipSetOptions parse_clip_set_options(cli::Args& args, const learn::ModelOptions* training) {
  ClipSetOptions o;
  o.alternates = !args.flag("no-alt");
  o.profile_file = parse_profile_file(args);
  if (training) o.tempos = parse_tempos(args);
  return o;
}

}  // namespace kinespec::tools
