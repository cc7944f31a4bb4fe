#pragma once
/// \file labelled_set.hpp
/// What `train` and `evaluate` share: a labelled clip folder streamed through the node's
/// pipeline, and the options of training.
#include <string>
#include <vector>

#include "cli.hpp"
#include "stream/training.hpp"

namespace kinespec::tools {

/// Streams every clip of DIR (alternates too unless --no-alt) through the pipeline; clips that
/// cannot be read are reported on stderr and skipped (`who` names the command). `parts`: the
/// embedding parts computed per window (stream::stream_clip). `tempos` (train --tempo): every
/// clip also streamed at each factor x its frame rate, as a clip of its take with that tempo.
[[nodiscard]] std::vector<stream::LabelledWindows> stream_clip_set(
    const std::string& dir, bool with_alternates, const stream::PipelineSettings& settings,
    const char* who, dsp::PartMask parts = {}, const std::vector<double>& tempos = {});

/// --embedding, --classifier, --shrinkage, --unknown-factor, --still-speed, --min-spread,
/// --smooth-s, --lead, --hold-s, and the pipeline options.
[[nodiscard]] stream::ModelOptions parse_train_options(cli::Args& args);
extern const char* const kTrainHelp;
/// --tempo LIST: the augmentation factors (none without it). Throws cli::UsageError on a factor
/// outside [0.25, 4], 1 or one given twice, and with `opts.false_unknown` set.
[[nodiscard]] std::vector<double> parse_tempos(cli::Args& args, const stream::ModelOptions& opts);

}  // namespace kinespec::tools
