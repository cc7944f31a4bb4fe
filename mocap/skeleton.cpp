#include "skeleton.hpp"

#include <cmath>
#include <numbers>

namespace kinespec::mocap {

int Skeleton::find(const std::string& name) const noexcept {
  for (std::size_t i = 0; i < joints.size(); ++i)
    if (joints[i].name == name) return static_cast<int>(i);
  return -1;
}

std::size_t Skeleton::channel_count() const noexcept {
  std::size_t n = 0;
  for (const Joint& j : joints) n += j.channels.size();
  return n;
}

Eigen::Matrix3d axis_rotation(int axis, double degrees) {
  const double a = degrees * std::numbers::pi / 180.0;
  const double c = std::cos(a), s = std::sin(a);
  Eigen::Matrix3d r;
  switch (axis) {
    case 0:
      r << 1, 0, 0, 0, c, -s, 0, s, c;
      break;
    case 1:
      r << c, 0, s, 0, 1, 0, -s, 0, c;
      break;
    default:
      r << c, -s, 0, s, c, 0, 0, 0, 1;
      break;
  }
  return r;
}

void forward_kinematics(const Skeleton& sk, const double* values, Pose& pose) {
  const std::size_t n = sk.joints.size();
  pose.positions.resize(n);
  pose.rotations.resize(n);
  std::size_t k = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const Joint& j = sk.joints[i];
    Eigen::Vector3d t = j.offset;
    Eigen::Matrix3d r = j.pre;
    for (Channel c : j.channels) {
      const double v = values ? values[k] : 0.0;
      ++k;
      // the neutral pose: rotations zero, translations the OFFSETs (a 6-channel joint's
      // position channels at zero would put every joint on its parent)
      if (!values && (c == Channel::x_position || c == Channel::y_position ||
                      c == Channel::z_position))
        continue;
      switch (c) {
        case Channel::x_position:
          t.x() = v;
          break;
        case Channel::y_position:
          t.y() = v;
          break;
        case Channel::z_position:
          t.z() = v;
          break;
        case Channel::x_rotation:
          r = r * axis_rotation(0, v);
          break;
        case Channel::y_rotation:
          r = r * axis_rotation(1, v);
          break;
        case Channel::z_rotation:
          r = r * axis_rotation(2, v);
          break;
      }
    }
    if (j.parent < 0) {
      pose.positions[i] = t;
      pose.rotations[i] = r;
    } else {
      const auto p = static_cast<std::size_t>(j.parent);
      pose.positions[i] = pose.positions[p] + pose.rotations[p] * t;
      pose.rotations[i] = pose.rotations[p] * r;
    }
  }
}

}  // namespace kinespec::mocap
