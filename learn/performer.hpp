#pragma once
/// \file performer.hpp
/// The causal per-performer pipeline of the node (and of `kinespec train`): pelvis frame and
/// height normalisation, causal IIR low-pass of the 48 feature channels, motion speed, a
/// sliding window of speeds, q1/qc every hop.
///
/// Streaming equals offline: the features of an update equal dsp::SpectrumAnalyzer::features
/// applied to the last `window_frames` speeds of motion_speed(sosfilt_steady(channels)) over
/// every frame since the pipeline (re)started (bridged frames included).

#include <array>
#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "dsp/embedding.hpp"
#include "dsp/filter_design.hpp"
#include "dsp/pose.hpp"
#include "dsp/sos_filter.hpp"
#include "dsp/spectrum.hpp"
#include "dsp/window_stats.hpp"
#include "mocap/detect_profile.hpp"
#include "mocap/profile.hpp"
#include "stream/settings.hpp"
#include "stream/wire.hpp"

namespace kinespec::learn {

/// A skeleton's proportions: the length of each of the label embedding's 13 segments
/// (dsp::kSegmentJoints: upper arms, forearms, thighs, shanks, feet, trunk, head, shoulder
/// girdle) in body heights, from one frame's world positions (`world`: 3 floats a joint) and its
/// profile. What the node compares with the skeletons a model was trained on: a mapping that
/// puts a role on the wrong joint makes some segment far shorter or longer than any of them.
using Proportions = std::array<double, dsp::kSegments>;
[[nodiscard]] Proportions skeleton_proportions(std::span<const float> world,
                                               const mocap::ResolvedProfile& profile,
                                               double body_height) noexcept;

/// The skeleton mapping a stream is served with: the sender's own (profile_joints, checked by
/// from_wire), else the built-in profile it names, else the one detect_profile finds
/// (built-ins, then the automatic mapping); std::nullopt if none fits. The node, training from
/// recordings and the report map a stream alike.
[[nodiscard]] std::optional<mocap::ResolvedProfile> profile_for(const stream::StreamInfo& info);

/// The pipeline's settings: stream/settings.hpp, their one home.
using stream::PipelineSettings;

/// Whether a window this full (0..1) may carry a label under PipelineSettings::min_fill. The fill
/// is a ratio of sample counts, so a window exactly at min_fill may come out a rounding error
/// below it: 1e-12 of slack.
[[nodiscard]] inline bool full_enough(double fill, double min_fill) noexcept {
  return fill + 1e-12 >= min_fill;
}

/// SpectrumAnalyzers (FFT plans and buffers) shared by the pipelines one thread runs, one per
/// (window length, dt), at most `capacity` of them: beyond that the least recently asked for
/// is dropped from the cache. A pipeline holds a shared reference to its analyzer, so one in
/// use lives on until its last stream is gone. Memory is bounded by the configuration, not by
/// the senders: one announcing a new rate every second would otherwise add an analyzer each
/// time (300 rates: 220 MB that stays). Not thread-safe.
class AnalyzerCache {
 public:
  explicit AnalyzerCache(dsp::FeatureWeights w, std::size_t capacity = 8)
      : weights_(w), capacity_(capacity < 1 ? 1 : capacity) {}
  /// Throws what SpectrumAnalyzer's constructor throws (and std::bad_alloc).
  std::shared_ptr<dsp::SpectrumAnalyzer> get(std::size_t window, double dt_s);
  [[nodiscard]] std::size_t size() const noexcept { return entries_.size(); }
  [[nodiscard]] std::size_t capacity() const noexcept { return capacity_; }

 private:
  struct Entry {
    std::size_t window;
    double dt_s;
    std::shared_ptr<dsp::SpectrumAnalyzer> analyzer;
    std::uint64_t used;
  };
  dsp::FeatureWeights weights_;
  std::size_t capacity_;
  std::vector<Entry> entries_;
  std::uint64_t clock_ = 0;
};

/// The result of one pushed frame.
struct PipelineOutput {
  bool update = false;     ///< a feature update is due (hop reached, >= 3 speeds: a
                           ///< 2-sample Hann window is all zeros)
  dsp::Features features;  ///< valid if update
  double fill = 0;         ///< speeds in the window / window length
  std::size_t window_frames = 0;
  double mean_speed = 0;  ///< mean speed in the window, body heights per second
  /// RMS over the 48 coordinates of their standard deviation over the posture window, body
  /// heights: how far the body moves about its mean posture (valid if update)
  double posture_spread = 0;
  /// The window's label embedding (dsp/embedding.hpp layout, kEmbeddingDims values), valid if
  /// update and until the next push.
  std::span<const double> embedding;
};

/// One performer's pipeline: the stream's state (filter, window, statistics). The spectrum
/// analyzer, whose FFT buffers are scratch, is the caller's: one per thread and (window, rate),
/// from an AnalyzerCache (the node's threads run each other's streams). push() never allocates.
class PerformerPipeline {
 public:
  /// `profile` indexes the stream's joints. Throws std::invalid_argument if the filter cannot be
  /// designed at `rate_hz` (e.g. cut-off at or above Nyquist) or body_height <= 0.
  /// `parts`: which parts of the label embedding to compute per update (the others stay 0):
  /// the node computes only what its model reads. `up_axis`: the world axis that points up in
  /// the stream's coordinates (0 x, 1 y, 2 z; up_axis_index of its description), read by
  /// tilt_swing alone: everything else is measured in the pelvis frame.
  PerformerPipeline(const PipelineSettings& s, double rate_hz, double body_height,
                    const mocap::ResolvedProfile& profile, dsp::PartMask parts = {},
                    int up_axis = 1);

  /// Feeds the next frame: world positions (3 per stream joint) and optionally the root
  /// orientation quaternion (w, x, y, z; nullptr if the stream sends none). `missing` frames
  /// before it were lost: they are bridged by linear interpolation of the feature channels.
  /// `analyzer`: one made for (window_length(), dt_s()) (AnalyzerCache::get), owned by the
  /// calling thread. Preconditions (validated by the caller): sizes match, values finite.
  PipelineOutput push(std::span<const float> world, const float* quat, unsigned missing,
                      dsp::SpectrumAnalyzer& analyzer) noexcept;

  /// Starts again: filter primed by the next frame, empty window.
  void reset() noexcept;

  [[nodiscard]] std::uint64_t frames_bridged() const noexcept { return bridged_; }
  /// The analyzer push() needs: AnalyzerCache::get(window_length(), dt_s()).
  [[nodiscard]] std::size_t window_length() const noexcept { return window_; }
  [[nodiscard]] const mocap::ResolvedProfile& profile() const noexcept { return profile_; }
  [[nodiscard]] double body_height() const noexcept { return height_; }
  [[nodiscard]] double dt_s() const noexcept { return dt_s_; }

 private:
  void feed(std::span<const double> raw) noexcept;
  void sample_accelerations() noexcept;

  PipelineSettings settings_;
  dsp::PartMask parts_;
  double dt_s_;
  double height_;
  mocap::ResolvedProfile profile_;
  dsp::SosFilterBank filter_;
  std::size_t window_;
  std::vector<double> raw_, prev_raw_, tmp_, filtered_, prev_filtered_;
  std::vector<double> prev_step_;  // filtered_ - prev_filtered_ at the last frame (accel_shape)
  std::vector<double> ring_;       // speeds, mirrored: ring_[i] == ring_[i + window_]
  dsp::WindowStats posture_;       // per speed sample: the 48 coordinates, 16 squared joint speeds
                                   // and as far as parts_ read them the pelvis velocity, 39 segment
                                   // direction components, 16 squared joint accelerations (block
                                   // sums: eighths of the window)
  std::vector<double> sample_, embedding_, stat_mean_, stat_var_;
  std::size_t head_ = 0, count_ = 0;
  double speed_sum_ = 0;
  bool have_prev_ = false;
  bool have_step_ = false;                                 // prev_step_ is valid
  Eigen::Vector3d prev_origin_ = Eigen::Vector3d::Zero();  // the pelvis, last frame (world)
  std::array<double, dsp::kTravelDims> travel_{};          // its velocity in the pelvis frame
  int up_axis_ = 1;                                        // the world's up axis (0, 1, 2)
  Eigen::Vector3d up_ = Eigen::Vector3d::UnitY();          // it in the pelvis frame, last frame
  unsigned since_update_ = 0;
  std::uint64_t bridged_ = 0;
};

}  // namespace kinespec::learn
