#pragma once
/// \file feature_input.hpp
/// From a clip to the 48 feature channels of METHOD.md section 1, and to world positions for
/// streaming.

#include <Eigen/Geometry>
#include <array>
#include <string>
#include <vector>

#include "profile.hpp"
#include "readers.hpp"

namespace kinespec::mocap {

/// How the pelvis frame's orientation is obtained.
///  - root_joint: R_root, the root joint's world orientation (METHOD.md; needs rotations);
///  - hips_and_spine: built from the hip and spine positions (dsp::pelvis_frame_from_points),
///    what a positions-only stream allows.
enum class PelvisOrientation { root_joint, hips_and_spine };

/// A clip with its profile and what the profile needs of the skeleton.
struct LoadedClip {
  Clip clip;
  ResolvedProfile profile;
  /// The body's axes (x left, y up, z forward, as dsp::pelvis_frame_from_points builds them)
  /// in the pelvis joint's own frame: the pelvis orientation streamed and used is
  /// R_pelvis * pelvis_axes. The identity for every skeleton of ../shared/cmu; a rig whose
  /// joints' axes lie along its bones (bandai-1: the pelvis' x runs up the spine) needs a
  /// permutation. See pelvis_axes().
  Eigen::Matrix3d pelvis_axes = Eigen::Matrix3d::Identity();
  double body_height = 0;  ///< body_height(skeleton, profile), file units
};

struct FeatureInput {
  std::vector<double> channels;  ///< frames x 48, pelvis frame, divided by body height
  std::size_t frames = 0;
  double rate_hz = 0;
  double body_height = 0;  ///< in file units
  ResolvedProfile profile;
};

/// Runs forward kinematics over every frame and maps the result to feature channels.
/// Throws std::runtime_error if the body height is not positive.
[[nodiscard]] FeatureInput feature_input(const LoadedClip& lc, PelvisOrientation orientation);

/// One frame's world positions of every joint (3 floats each) and the pelvis orientation
/// (R_pelvis * pelvis_axes) as a unit quaternion (w, x, y, z), as a capture system streams them.
void world_frame(const LoadedClip& lc, std::size_t frame, Pose& scratch, std::vector<float>& xyz,
                 std::array<float, 4>& root_wxyz);

/// The body's axes in the pelvis joint's frame, read from the rest pose (hips and spine, where
/// they are children of the pelvis, are fixed in its frame whatever the rest pose is). Rounded to
/// the nearest signed permutation of the axes when within 30 degrees of one (joint axes are set
/// along the body's or along the bones; this keeps an exact identity for a T-pose whose hips
/// lie a little forward).
[[nodiscard]] Eigen::Matrix3d pelvis_axes(const Skeleton& sk, const ResolvedProfile& profile);

/// Loads a clip and resolves its profile: `profile_file` if given, else `profile.txt` in the
/// clip's folder or any folder above it (the nearest), else detected (built-in profiles, then
/// the automatic mapping). Throws ParseError / std::runtime_error naming the file.
[[nodiscard]] LoadedClip load_clip(const std::string& path, std::optional<double> rate_hz = {},
                                   const std::string& profile_file = "");

/// The nearest `profile.txt` in the folder of `clip_path` or above it, or "" if none.
[[nodiscard]] std::string profile_beside(const std::string& clip_path);

}  // namespace kinespec::mocap
