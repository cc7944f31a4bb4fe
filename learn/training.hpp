#pragma once
/// \file training.hpp
/// Training and evaluating the category model on labelled clips, with exactly the node's
/// per-stream code: PerformerPipeline for the windows, Labeller for the labels.

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "kinespec.pb.h"
#include "mocap/feature_input.hpp"
#include "model.hpp"
#include "stream/sequence_tracker.hpp"
#include "stream/wire.hpp"

namespace kinespec::learn {

/// One update of a clip streamed through the pipeline.
struct ClipWindow {
  std::uint64_t frame = 0;  ///< index of the newest frame in the window
  double fill = 0, mean_speed = 0, posture_spread = 0;
  dsp::Features features;
  std::vector<double> embedding;  ///< kEmbeddingDims values
  /// The same as the pipeline's output (for a Labeller).
  [[nodiscard]] PipelineOutput output() const noexcept;
};

/// A labelled clip and its windows.
struct LabelledWindows {
  std::string name;  ///< "category/file" (alternates: "alt/<source>/category/file")
  std::string category;
  std::string take;     ///< the CMU trial, e.g. "35_01": every copy of a take shares it
  std::string subject;  ///< the take's prefix before '_', e.g. "35"
  double rate_hz = 0;
  std::vector<ClipWindow> windows;  ///< every update, warming up included
  /// 1: as recorded; otherwise a copy for training played `tempo` times as fast (train --tempo)
  double tempo = 1;
  /// the clip's skeleton at its first frame (none for ranges of recordings)
  std::optional<Proportions> proportions{};
};

/// The proportions of a clip's skeleton at its first frame (skeleton_proportions).
[[nodiscard]] Proportions clip_proportions(const mocap::LoadedClip& clip);

/// Streams every frame of `clip` through a PerformerPipeline (root orientation streamed, Y up,
/// as replay does) and keeps every update. `parts`: the embedding parts to compute (all by
/// default; a model's parts are enough to train or score it, and cost less per frame).
[[nodiscard]] std::vector<ClipWindow> stream_clip(const mocap::LoadedClip& clip,
                                                  const PipelineSettings& settings,
                                                  AnalyzerCache& analyzers,
                                                  dsp::PartMask parts = {});

/// A labelled range of a recording: what stream `stream` sent from `start_s` to `end_s`
/// seconds after the recording's first record (receive times), and what it is an example of.
struct LabelledRange {
  std::string stream, label;
  double start_s = 0, end_s = 0;
  std::size_t line = 0;  ///< in its ranges file
};


/// One recorded session of a stream streamed as the node streams it: its description's rate,
/// body height and profile, frames taken in sequence order, short gaps bridged and long ones
/// restarting the window (stream::SequenceTracker). For training from recordings and for reports.
class SessionStreamer {
 public:
  SessionStreamer(const stream::StreamInfo& info, const mocap::ResolvedProfile& profile,
                  const PipelineSettings& settings, AnalyzerCache& analyzers,
                  dsp::PartMask parts = {});
  /// The frame of sequence `seq` (in increasing order): the pipeline's output, or nothing for a
  /// frame that does not fit the description or that the tracker drops.
  std::optional<PipelineOutput> push(std::uint64_t seq, const wire::SkeletonFrame& f);
  [[nodiscard]] double rate_hz() const noexcept { return rate_hz_; }

 private:
  std::size_t joints_;
  double rate_hz_;
  PerformerPipeline pipe_;
  std::shared_ptr<dsp::SpectrumAnalyzer> analyzer_;
  stream::SequenceTracker sequence_;
};

/// Reads a ranges file: one range a line, `stream<TAB>start<TAB>end<TAB>label` (seconds; a
/// first line starting with "stream" is a header; blank lines and lines starting with '#' are
/// skipped). Throws std::runtime_error naming FILE:LINE and what is wrong.
[[nodiscard]] std::vector<LabelledRange> read_ranges(const std::string& path);

/// Each range of the recording at `path` streamed through exactly the node's pipeline, as the
/// node would have: the stream's description as recorded (skeleton, rate, body height, profile
/// as the node finds it), its frames of that session in sequence order, short gaps bridged and
/// long ones restarting the window as in the node. One LabelledWindows per range, named
/// "<label>/<recording file>#<stream>@<start>-<end>", its take that name (each range is a take
/// of its own) and its subject the stream id (a performer). Throws std::runtime_error naming the
/// recording and the range's line for a stream with no description or no frame in the range.
[[nodiscard]] std::vector<LabelledWindows> stream_recorded_ranges(
    const std::string& path, const std::vector<LabelledRange>& ranges,
    const PipelineSettings& settings, AnalyzerCache& analyzers, dsp::PartMask parts = {});

/// Whether a window is a training example: at least min_fill full and not 'still' (is_still).
[[nodiscard]] bool is_training_window(const ClipWindow& w, const PipelineSettings& s,
                                      double still_speed, double still_spread) noexcept;

/// Trains a model from the training windows of `clips` (categories in order of first
/// appearance; a category without a training window is left out). Throws std::runtime_error if
/// fewer than 2 categories remain.
[[nodiscard]] Model train_model(const std::vector<const LabelledWindows*>& clips,
                                const ModelOptions& options);
[[nodiscard]] Model train_model(const std::vector<LabelledWindows>& clips,
                                const ModelOptions& options);

/// The labels of one clip's updates under `model`, as the node publishes them.
struct ClipLabels {
  std::vector<int> raw, smoothed;  ///< per labelled window (fill >= min_fill), Model classes
  std::vector<double> confidence;
  std::uint64_t first_frame = 0;  ///< newest frame of the first labelled window
  double labelled_s = 0;          ///< time covered by the labelled windows
};
[[nodiscard]] ClipLabels label_clip(const Model& model, const LabelledWindows& clip);

}  // namespace kinespec::learn
