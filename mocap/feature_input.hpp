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

struct FeatureInput {
  std::vector<double> channels;  ///< frames x 48, pelvis frame, divided by body height
  std::size_t frames = 0;
  double rate_hz = 0;
  double body_height = 0;  ///< in file units
  ResolvedProfile profile;
};

/// Runs forward kinematics over every frame and maps the result to feature channels.
/// Throws std::runtime_error if the body height is not positive.
[[nodiscard]] FeatureInput feature_input(const Clip& clip, const ResolvedProfile& profile,
                                         PelvisOrientation orientation);

/// One frame's world positions of every joint (3 floats each) and the root orientation as a
/// unit quaternion (w, x, y, z), as a capture system streams them.
void world_frame(const Clip& clip, std::size_t frame, Pose& scratch, std::vector<float>& xyz,
                 std::array<float, 4>& root_wxyz);

/// Loads a clip and resolves its profile: `profile_file` if given, else detected from the
/// joint names. Throws ParseError / std::runtime_error naming the file.
struct LoadedClip {
  Clip clip;
  ResolvedProfile profile;
};
[[nodiscard]] LoadedClip load_clip(const std::string& path, std::optional<double> rate_hz = {},
                                   const std::string& profile_file = "");

}  // namespace kinespec::mocap
