#pragma once
/// \file skeleton.hpp
/// A skeleton hierarchy with per-frame channel values, as read from BVH or ASF/AMC, and forward
/// kinematics to world joint positions.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstddef>
#include <string>
#include <vector>

namespace kinespec::mocap {

enum class Channel { x_position, y_position, z_position, x_rotation, y_rotation, z_rotation };

/// One joint. Its world transform is
///   R_j = R_parent * pre * Rot(channels),   p_j = p_parent + R_parent * t
/// where Rot multiplies the elementary rotations in the order the channels are listed
/// (BVH `Zrotation Xrotation Yrotation` -> Rz * Rx * Ry) and t is the joint's translation: its
/// offset, with each axis that has a position channel replaced by that channel's value (as
/// Blender's BVH importer and MotionBuilder read them: a 6-channel joint's position channels are
/// its translation in place of the OFFSET, for the root and every other joint; for ASF the
/// root's tx/ty/tz are its place). `pre` is the identity for BVH; for ASF it carries the bone's
/// `axis` frame (C_parent^-1 * C_bone). The root's parent transform is the identity.
struct Joint {
  std::string name;
  int parent = -1;  ///< index of the parent joint, -1 for the root; parents precede children
  Eigen::Vector3d offset = Eigen::Vector3d::Zero();
  Eigen::Matrix3d pre = Eigen::Matrix3d::Identity();
  std::vector<Channel> channels;
  bool end_site = false;  ///< a BVH End Site / the tip of an ASF leaf bone (no channels)
};

struct Skeleton {
  std::vector<Joint> joints;
  /// Index of the joint named `name`, or -1.
  [[nodiscard]] int find(const std::string& name) const noexcept;
  [[nodiscard]] std::size_t channel_count() const noexcept;
};

/// A clip: a skeleton and `frames` rows of channel values (degrees for rotations, file units for
/// positions), in joint order then channel order.
struct Clip {
  Skeleton skeleton;
  std::size_t frames = 0;
  double frame_time_s = 0.0;   ///< from the file; see rate override in the readers
  std::vector<double> values;  ///< frames x skeleton.channel_count()
  std::string format;          ///< "bvh" or "asf/amc"
  std::string units;           ///< what a position unit is, as far as the file says
  std::string source;          ///< file path(s)
  [[nodiscard]] double rate_hz() const noexcept { return 1.0 / frame_time_s; }
};

/// World positions and orientations of every joint for one frame.
struct Pose {
  std::vector<Eigen::Vector3d> positions;
  std::vector<Eigen::Matrix3d> rotations;
};

/// Forward kinematics of one frame's channel values, or of the neutral pose if `values` is null:
/// rotations zero and every joint at its OFFSET (the rest pose a BVH file's hierarchy draws).
/// Reuses `pose`'s storage.
void forward_kinematics(const Skeleton& sk, const double* values, Pose& pose);

/// The elementary rotation about an axis by `degrees`.
[[nodiscard]] Eigen::Matrix3d axis_rotation(int axis, double degrees);

}  // namespace kinespec::mocap
