#pragma once
/// \file embedding.hpp
/// The label embedding of a window (README, "The label embedding"): what the category label is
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
/// The posture window is the speed window's latest whole eighths (dsp::WindowStats with 8
/// blocks): 7/8 to all of it.
///
/// A model uses a subset of the parts (recorded in the model file).

#include <array>
#include <cstddef>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "pose.hpp"

namespace kinespec::dsp {

enum class EmbeddingPart { features, posture_mean, posture_std, joint_speed, segment_dirs, travel };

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

inline constexpr std::size_t kEmbeddingParts = 6;
inline constexpr std::size_t kTravelDims = 3;
inline constexpr std::size_t kEmbeddingDims =
    2 + 2 * kFeatureChannels + kMajorJoints + 3 * kSegments + kTravelDims;
/// Per frame the pipeline keeps 48 coordinates, 16 squared joint speeds, the 3 components of the
/// pelvis's velocity and 39 segment direction components in its WindowStats, in this order: a
/// model without segment_dirs keeps the first 64 or 67 (with travel) sums a frame, not 106.
inline constexpr std::size_t kPostureSampleDims =
    kFeatureChannels + kMajorJoints + kTravelDims + 3 * kSegments;
inline constexpr std::size_t kTravelSampleOffset = kFeatureChannels + kMajorJoints;
inline constexpr std::size_t kSegmentSampleOffset = kTravelSampleOffset + kTravelDims;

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
  }
  return {0, 0};
}

[[nodiscard]] std::string_view to_string(EmbeddingPart p) noexcept;
/// "features", "posture_mean", "posture_std", "joint_speed", "segment_dirs", "travel". Throws
/// std::invalid_argument
/// naming the value and the choices.
[[nodiscard]] EmbeddingPart parse_embedding_part(std::string_view s);
/// A comma-separated list of parts, e.g. "features,posture_mean". Throws std::invalid_argument
/// on an empty list, an unknown or a repeated part.
[[nodiscard]] std::vector<EmbeddingPart> parse_embedding_parts(std::string_view list);
[[nodiscard]] std::string to_string(const std::vector<EmbeddingPart>& parts);
/// Which parts of the embedding are computed (the others are left as they are).
struct PartMask {
  std::array<bool, kEmbeddingParts> on{true, true, true, true, true, true};
  [[nodiscard]] static PartMask of(const std::vector<EmbeddingPart>& parts) noexcept;
  [[nodiscard]] bool operator[](EmbeddingPart p) const noexcept { return on[std::size_t(p)]; }
};

/// Writes the embedding of a window (file comment) from its features and the mean and variance
/// of its per-frame posture samples (kPostureSampleDims values: the 48 coordinates, the 16
/// squared joint speeds, the pelvis velocity, the 39 segment direction components), for the
/// parts in `mask`. Never allocates.
void window_embedding(double q1, double qc, std::span<const double> mean,
                      std::span<const double> variance, const PartMask& mask,
                      std::span<double> out) noexcept;

/// The indices into the full embedding that `parts` select, in the order given.
[[nodiscard]] std::vector<int> embedding_indices(const std::vector<EmbeddingPart>& parts);

}  // namespace kinespec::dsp
