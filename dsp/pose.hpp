#pragma once
/// \file pose.hpp
/// Joint positions in the pelvis frame, normalised by body height (METHOD.md section 1).

#include <Eigen/Core>
#include <array>
#include <cstddef>
#include <span>

namespace kinespec::dsp {

/// The 16 major joints of METHOD.md, in the order the feature channels use them
/// (channel 3*i + axis belongs to joint i).
inline constexpr std::size_t kMajorJoints = 16;
inline constexpr std::size_t kFeatureChannels = 3 * kMajorJoints;
inline constexpr std::array<const char*, kMajorJoints> kMajorJointNames = {
    "left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist",
    "left_fingers",  "right_fingers",  "left_knee",  "right_knee",  "left_ankle", "right_ankle",
    "left_toes",     "right_toes",     "neck",       "head"};

/// The pelvis orientation built from positions only (when no root orientation is streamed):
/// x = unit(left_hip - right_hip); y = the part of (spine - mid_hip) orthogonal to x, unit;
/// z = x cross y. Columns of the result are x, y, z in world coordinates. If the points are
/// degenerate (coincident hips, spine on the hip line), returns the identity.
[[nodiscard]] Eigen::Matrix3d pelvis_frame_from_points(const Eigen::Vector3d& left_hip,
                                                       const Eigen::Vector3d& right_hip,
                                                       const Eigen::Vector3d& spine) noexcept;

/// Writes the 48 feature channels p_local = R^T (p_world - origin) / body_height for the 16
/// major joints. `world` holds 3 values per joint of the source skeleton; `joint_index[i]` is
/// the source joint of major joint i. Preconditions (checked by the caller): indices in range,
/// body_height > 0, out.size() == 48.
void to_pelvis_frame(std::span<const float> world, const std::array<int, kMajorJoints>& joint_index,
                     const Eigen::Matrix3d& rotation, const Eigen::Vector3d& origin,
                     double body_height, std::span<double> out) noexcept;
void to_pelvis_frame(std::span<const double> world,
                     const std::array<int, kMajorJoints>& joint_index,
                     const Eigen::Matrix3d& rotation, const Eigen::Vector3d& origin,
                     double body_height, std::span<double> out) noexcept;

}  // namespace kinespec::dsp
