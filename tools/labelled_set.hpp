#pragma once
/// \file labelled_set.hpp
/// What `train` and `evaluate` share: a labelled clip folder streamed through the node's
/// pipeline, and the options of training.
#include <string>
#include <vector>

#include "cli.hpp"
#include "offline_options.hpp"
#include "learn/training.hpp"

namespace kinespec::tools {

/// Which clips of a folder are streamed, and how.
struct ClipSetOptions {
  bool alternates = true;    ///< DIR/alt/<source>/<category>/ too (not with --no-alt)
  std::string profile_file;  ///< --profile: every clip's joint mapping ("": profile.txt, detection)
  /// --tempo (training only): every clip also streamed at each factor x its frame rate, as a
  /// clip of its take with that tempo
  std::vector<double> tempos;
};

/// Streams every clip of DIR through the pipeline; clips that cannot be read are reported on
/// stderr and skipped (`who` names the command). `parts`: the embedding parts computed per
/// window (learn::stream_clip). Recordings with labelled ranges keep their own profiles.
[[nodiscard]] std::vector<learn::LabelledWindows> stream_clip_set(
    const std::string& dir, const ClipSetOptions& clips, const learn::PipelineSettings& settings,
    const char* who, dsp::PartMask parts = {});

/// --no-alt, --profile FILE and, for a training (`training` given), --tempo LIST: the
/// augmentation factors. Throws cli::UsageError on a factor outside [0.25, 4], 1 or one given
/// twice, and with `training->false_unknown` set.
[[nodiscard]] ClipSetOptions parse_clip_set_options(cli::Args& args,
                                                    const learn::ModelOptions* training);
/// The help of --no-alt (then kProfileFileHelp, offline_options.hpp).
inline constexpr const char* kNoAltHelp =
    "  --no-alt              leave out the alternates DIR/alt/<source>/<category>/\n";

/// --embedding, --classifier, --shrinkage, --unknown-factor, --still-speed, --min-spread,
/// --smooth-s, --lead, --hold-s, and the pipeline options.
/// `chosen`, if given, says whether --embedding, --part-weights or --false-unknown was given:
/// if none was, train and evaluate use the few-shot ones where every category has at most
/// learn::kFewExamples takes (decide_options).
[[nodiscard]] learn::ModelOptions parse_train_options(cli::Args& args, bool* chosen = nullptr);

/// The parts to stream a set with before decide_options: `o`'s, and the few-shot ones too unless
/// the user chose.
[[nodiscard]] dsp::PartMask parts_to_stream(const learn::ModelOptions& o, bool chosen);

/// After streaming: the few-shot options if the user chose none and the examples are few, said
/// on stderr by `who` (how many takes a category has at most).
void decide_options(learn::ModelOptions& o, bool chosen,
                    const std::vector<learn::LabelledWindows>& clips, const char* who);
extern const char* const kTrainHelp;

}  // namespace kinespec::tools
