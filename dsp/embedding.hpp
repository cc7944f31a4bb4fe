#pragma once
/// \file embedding.hpp
/// The label embedding of a window (docs/labels.md, "The label embedding"): what the category label is
/// computed from. q1 and qc stay the published features; the embedding holds them and adds what
/// separates categories that overlap in the (q1, qc) plane. Layout of the full vector:
///
///   [0, 2)     features      q1, qc of the window
///   [2, 50)    posture_mean  mean of each of the 48 pelvis-frame, height-normalised, low-passed
///                            joint coordinates over the posture window (channel order of
///                            pose.hpp)
///   [50, 98)   posture_std   their standard deviation over it (population)
///   [98, 114)  joint_speed   ln of the RMS speed of each of the 16 major joints over it (body
///                            heights per second), ln(max(ms, 1e-12)) / 2
///   [114, 153) segment_dirs  the mean over the posture window of each of 13 segments' unit
///                            direction in the pelvis frame (kSegments: upper arms, forearms,
///                            thighs, shanks, feet, trunk, head, shoulder girdle): how the body
///                            is held, whatever the skeleton's proportions and joint placement
///   [153, 156) travel        the mean over the posture window of the pelvis's velocity in the
///                            pelvis frame (body heights per second; x left, y up, z forward
///                            of the frame): where the body goes relative to where it faces
///                            (forward, back, sideways, on the spot), which no joint
///                            coordinate in the pelvis frame sees
///   [156, 159) travel_dir    travel / max(|travel|, 0.05): the direction the body goes in the
///                            pelvis frame whatever its pace (shorter than 1 when on the spot)
///   [159, 162) travel_spread the standard deviation of the pelvis velocity's components over the
///                            posture window (body heights per second): the stride's sway, bob
///                            and surge
///   [162, 178) speed_shape   joint_speed less its mean over the 16 joints: which joints carry
///                            the movement, whatever its energy (a tired and an eager wave differ
///                            in level, not in shape)
///   [178, 194) accel_shape   the same for the joints' RMS acceleration, ln(max(ma, 1e-12)) / 2
///                            less its mean: with speed_shape, how fast each joint turns back
///   [194, 233) swing_shape   the standard deviation of each segment direction component over
///                            the posture window, divided by the root sum of squares of all 39
///                            (0 if all are 0): which segments swing, and which way, whatever
///                            how far
///   [233, 234) travel_pace   ln(max(|travel|, 0.05)): how fast the body goes, on a log scale,
///                            where a mood that quickens or slows every movement shifts every
///                            movement alike (a dash is faster than a run in every style, but one
///                            style's run is as fast as another's dash)
///   [234, 237) twist         the shoulder girdle's mean direction (left to right shoulder) in
///                            the pelvis frame, segment_dirs' last three: how the shoulders are
///                            turned and tilted against the hips (a walk to the side with the
///                            chest kept to the front), without the 36 values of the limbs'
///                            directions, which change with the mood
///   [237, 238) tilt_swing    the standard deviation over the posture window of the trunk's
///                            (pelvis -> neck) component along the stream's world up axis, the
///                            cosine of its tilt from the vertical: how much the trunk bends and
///                            straightens against gravity (a bow), which the pelvis frame, tilting
///                            with the trunk, does not see
/// The parts from speed_shape to swing_shape describe a movement's shape apart from its energy and
/// pace, what stays when the same movement is performed in another mood: the few-shot options read
/// them with the travel parts (docs/teaching.md).
/// The posture window is the speed window's latest whole eighths (dsp::WindowStats with 8
/// blocks): 7/8 to all of it.
///
/// A model uses a subset of the parts (recorded in the model file).

#include <array>
#include <cstddef>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "pose.hpp"

namespace kinespec::dsp {

enum class EmbeddingPart {
  features,
  posture_mean,
  posture_std,
  joint_speed,
  segment_dirs,
  travel,
  travel_dir,
  travel_spread,
  speed_shape,
  accel_shape,
  swing_shape,
  travel_pace,
  twist,
  tilt_swing
};

/// A body segment from major joint `from` to `to` (dsp::kMajorJointNames indices; -1 = the
/// pelvis, the frame's origin).
struct Segment {
  int from, to;
};
inline constexpr std::size_t kSegments = 13;
inline constexpr std::array<Segment, kSegments> kSegmentJoints = {{
    {0, 2},
    {1, 3},  // upper arms: shoulder -> elbow
    {2, 4},
    {3, 5},  // forearms: elbow -> wrist
    {-1, 8},
    {-1, 9},  // thighs: pelvis -> knee (the hips are not among the major joints)
    {8, 10},
    {9, 11},  // shanks: knee -> ankle
    {10, 12},
    {11, 13},  // feet: ankle -> toes
    {-1, 14},  // trunk: pelvis -> neck
    {14, 15},  // head: neck -> head
    {0, 1},    // shoulder girdle: left -> right shoulder
}};
/// The segments' names, in kSegmentJoints order (messages).
inline constexpr std::array<const char*, kSegments> kSegmentNames = {
    "left upper arm", "right upper arm", "left forearm", "right forearm",
    "left thigh",     "right thigh",     "left shank",   "right shank",
    "left foot",      "right foot",      "trunk",        "head",
    "shoulder girdle"};

inline constexpr std::size_t kEmbeddingParts = 14;
inline constexpr std::size_t kTravelDims = 3;
inline constexpr std::size_t kEmbeddingDims =
    2 + 2 * kFeatureChannels + 3 * kMajorJoints + 6 * kSegments + 3 * kTravelDims + 1 + 3 + 1;
/// Per frame the pipeline keeps 48 coordinates, 16 squared joint speeds, the 3 components of the
/// pelvis's velocity, 39 segment direction components, the trunk's up component and 16 squared
/// joint accelerations in its WindowStats, in this order, as far as its parts need
/// (PartMask::sample_dims): the default model's parts keep 64 sums a frame, not 123.
inline constexpr std::size_t kPostureSampleDims =
    kFeatureChannels + 2 * kMajorJoints + kTravelDims + 3 * kSegments + 1;
inline constexpr std::size_t kTravelSampleOffset = kFeatureChannels + kMajorJoints;
inline constexpr std::size_t kSegmentSampleOffset = kTravelSampleOffset + kTravelDims;
inline constexpr std::size_t kTiltSampleOffset = kSegmentSampleOffset + 3 * kSegments;
inline constexpr std::size_t kAccelSampleOffset = kTiltSampleOffset + 1;
/// The trunk among kSegmentJoints (pelvis -> neck): tilt_swing's segment.
inline constexpr std::size_t kTrunkSegment = 10;
static_assert(kSegmentJoints[kTrunkSegment].from == -1 && kSegmentJoints[kTrunkSegment].to == 14);

/// Writes the 13 segments' unit directions (3 x kSegments values; a segment of zero length gives
/// zeros) of the 48 pelvis-frame coordinates `coords` into `out`. Never allocates.
void segment_directions(std::span<const double> coords, std::span<double> out) noexcept;

struct PartRange {
  std::size_t offset, size;
};
[[nodiscard]] constexpr PartRange part_range(EmbeddingPart p) noexcept {
  switch (p) {
    case EmbeddingPart::features:
      return {0, 2};
    case EmbeddingPart::posture_mean:
      return {2, kFeatureChannels};
    case EmbeddingPart::posture_std:
      return {2 + kFeatureChannels, kFeatureChannels};
    case EmbeddingPart::joint_speed:
      return {2 + 2 * kFeatureChannels, kMajorJoints};
    case EmbeddingPart::segment_dirs:
      return {2 + 2 * kFeatureChannels + kMajorJoints, 3 * kSegments};
    case EmbeddingPart::travel:
      return {2 + 2 * kFeatureChannels + kMajorJoints + 3 * kSegments, kTravelDims};
    case EmbeddingPart::travel_dir:
      return {2 + 2 * kFeatureChannels + kMajorJoints + 3 * kSegments + kTravelDims, kTravelDims};
    case EmbeddingPart::travel_spread:
      return {2 + 2 * kFeatureChannels + kMajorJoints + 3 * kSegments + 2 * kTravelDims,
              kTravelDims};
    case EmbeddingPart::speed_shape:
      return {2 + 2 * kFeatureChannels + kMajorJoints + 3 * kSegments + 3 * kTravelDims,
              kMajorJoints};
    case EmbeddingPart::accel_shape:
      return {2 + 2 * kFeatureChannels + 2 * kMajorJoints + 3 * kSegments + 3 * kTravelDims,
              kMajorJoints};
    case EmbeddingPart::swing_shape:
      return {2 + 2 * kFeatureChannels + 3 * kMajorJoints + 3 * kSegments + 3 * kTravelDims,
              3 * kSegments};
    case EmbeddingPart::travel_pace:
      return {2 + 2 * kFeatureChannels + 3 * kMajorJoints + 6 * kSegments + 3 * kTravelDims, 1};
    case EmbeddingPart::twist:
      return {2 + 2 * kFeatureChannels + 3 * kMajorJoints + 6 * kSegments + 3 * kTravelDims + 1, 3};
    case EmbeddingPart::tilt_swing:
      return {2 + 2 * kFeatureChannels + 3 * kMajorJoints + 6 * kSegments + 3 * kTravelDims + 4, 1};
  }
  return {0, 0};
}

[[nodiscard]] std::string_view to_string(EmbeddingPart p) noexcept;
/// "features", "posture_mean", "posture_std", "joint_speed", "segment_dirs", "travel",
/// "travel_dir", "travel_spread", "speed_shape", "accel_shape", "swing_shape", "travel_pace",
/// "twist", "tilt_swing". Throws std::invalid_argument naming the value and the choices.
[[nodiscard]] EmbeddingPart parse_embedding_part(std::string_view s);
/// A comma-separated list of parts, e.g. "features,posture_mean". Throws std::invalid_argument
/// on an empty list, an unknown or a repeated part.
[[nodiscard]] std::vector<EmbeddingPart> parse_embedding_parts(std::string_view list);
[[nodiscard]] std::string to_string(const std::vector<EmbeddingPart>& parts);
/// A part's weight in the classifier's standardised space (ClassifierSpec::weights).
struct PartWeight {
  EmbeddingPart part;
  double weight;
  bool operator==(const PartWeight&) const = default;
};
/// "swing_shape=0.4,travel=2" (empty: none). Throws std::invalid_argument on an unknown or
/// repeated part, or a weight that is not a finite number > 0.
[[nodiscard]] std::vector<PartWeight> parse_part_weights(std::string_view list);
[[nodiscard]] std::string to_string(const std::vector<PartWeight>& weights);
/// The first part `weights` weighs that `parts` does not hold, if any.
[[nodiscard]] std::optional<EmbeddingPart> unheld_weight(const std::vector<EmbeddingPart>& parts,
                                                         const std::vector<PartWeight>& weights);
/// Which parts of the embedding are computed (the others are left as they are).
struct PartMask {
  std::array<bool, kEmbeddingParts> on = all();
  [[nodiscard]] static PartMask of(const std::vector<EmbeddingPart>& parts) noexcept;
  [[nodiscard]] bool operator[](EmbeddingPart p) const noexcept { return on[std::size_t(p)]; }
  /// The pelvis velocity is sampled (travel, travel_dir, travel_spread, travel_pace).
  [[nodiscard]] bool travel() const noexcept;
  /// The segment directions are sampled (segment_dirs, swing_shape, twist, tilt_swing), and with
  /// them the trunk's up component.
  [[nodiscard]] bool segments() const noexcept;
  /// How many of the per-frame posture sample's values (kPostureSampleDims layout) the parts
  /// read: 64, 67 (the pelvis velocity), 107 (the segment directions and the trunk's up
  /// component) or all 123 (accel_shape).
  [[nodiscard]] std::size_t sample_dims() const noexcept;

 private:
  static constexpr std::array<bool, kEmbeddingParts> all() noexcept {
    std::array<bool, kEmbeddingParts> a{};
    a.fill(true);
    return a;
  }
};

/// Writes the embedding of a window (file comment) from its features and the mean and variance
/// of its per-frame posture samples (kPostureSampleDims values: the 48 coordinates, the 16
/// squared joint speeds, the pelvis velocity, the 39 segment direction components, the trunk's
/// component along the world up axis, the 16 squared joint accelerations), for the parts in
/// `mask`. Never allocates.
void window_embedding(double q1, double qc, std::span<const double> mean,
                      std::span<const double> variance, const PartMask& mask,
                      std::span<double> out) noexcept;

/// The indices into the full embedding that `parts` select, in the order given.
[[nodiscard]] std::vector<int> embedding_indices(const std::vector<EmbeddingPart>& parts);
/// ClassifierSpec::weights for embedding_indices(parts): each index its part's weight, else 1
/// (empty if `weights` is). Throws std::invalid_argument on a weighted part `parts` lacks.
[[nodiscard]] std::vector<double> index_weights(const std::vector<EmbeddingPart>& parts,
                                                const std::vector<PartWeight>& weights);

}  // namespace kinespec::dsp
