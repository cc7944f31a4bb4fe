#include "pose.hpp"

#include <Eigen/Geometry>

namespace kinespec::dsp {

Eigen::Matrix3d pelvis_frame_from_points(const Eigen::Vector3d& left_hip,
                                         const Eigen::Vector3d& right_hip,
                                         const Eigen::Vector3d& spine) noexcept {
  const Eigen::Vector3d across = left_hip - right_hip;
  const double n = across.norm();
  if (!(n > 1e-12)) return Eigen::Matrix3d::Identity();
  const Eigen::Vector3d x = across / n;
  Eigen::Vector3d up = spine - 0.5 * (left_hip + right_hip);
  up -= x * x.dot(up);
  const double u = up.norm();
  if (!(u > 1e-12)) return Eigen::Matrix3d::Identity();
  const Eigen::Vector3d y = up / u;
  Eigen::Matrix3d r;
  r.col(0) = x;
  r.col(1) = y;
  r.col(2) = x.cross(y);
  return r;
}

namespace {
template <class T>
void to_frame(std::span<const T> world, const std::array<int, kMajorJoints>& idx,
              const Eigen::Matrix3d& rotation, const Eigen::Vector3d& origin, double height,
              std::span<double> out) noexcept {
  const Eigen::Matrix3d rt = rotation.transpose() / height;
  for (std::size_t i = 0; i < kMajorJoints; ++i) {
    const std::size_t j = 3 * static_cast<std::size_t>(idx[i]);
    // (static_cast, not double(x): `p(double(world[j]), ...)` declares a function to clang)
    const Eigen::Vector3d p(static_cast<double>(world[j]), static_cast<double>(world[j + 1]),
                            static_cast<double>(world[j + 2]));
    const Eigen::Vector3d l = rt * (p - origin);
    out[3 * i] = l.x();
    out[3 * i + 1] = l.y();
    out[3 * i + 2] = l.z();
  }
}
}  // namespace

void to_pelvis_frame(std::span<const float> world, const std::array<int, kMajorJoints>& idx,
                     const Eigen::Matrix3d& rotation, const Eigen::Vector3d& origin, double height,
                     std::span<double> out) noexcept {
  to_frame(world, idx, rotation, origin, height, out);
}
void to_pelvis_frame(std::span<const double> world, const std::array<int, kMajorJoints>& idx,
                     const Eigen::Matrix3d& rotation, const Eigen::Vector3d& origin, double height,
                     std::span<double> out) noexcept {
  to_frame(world, idx, rotation, origin, height, out);
}

}  // namespace kinespec::dsp
