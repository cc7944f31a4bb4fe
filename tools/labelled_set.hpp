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
/// embedding parts computed per window (stream::stream_clip).
[[nodiscard]] std::vector<stream::LabelledWindows> stream_clip_set(
    const std::string& dir, bool with_alternates, const stream::PipelineSettings& settings,
    const char* who, dsp::PartMask parts = {});

/// --embedding, --classifier, --shrinkage, --unknown-factor, --still-speed, --min-spread,
/// --smooth-s, --lead, --hold-s, and the pipeline options.
[[nodiscard]] stream::ModelOptions parse_train_options(cli::Args& args);
extern const char* const kTrainHelp;

}  // namespace kinespec::tools
