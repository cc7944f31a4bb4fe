#include "detect_profile.hpp"

#include <limits>
#include <stdexcept>

#include "skeleton_map.hpp"

namespace kinespec::mocap {

ResolvedProfile detect_profile(const std::vector<std::string>& names,
                               const std::vector<int>& parents,
                               const std::vector<Eigen::Vector3d>* pose) {
  std::string best, tried;
  std::size_t best_missing = std::numeric_limits<std::size_t>::max();
  std::vector<std::string> best_list;
  for (const auto& p : builtin_profiles()) {
    if (auto r = resolve(p, names)) return *r;
    const auto m = missing_joints(p, names);
    tried += (tried.empty() ? "" : ", ") + p.name;
    if (m.size() < best_missing) {
      best_missing = m.size();
      best = p.name;
      best_list = m;
    }
  }
  std::string msg = "skeleton matches no built-in profile (" + tried + "); closest is " + best +
                    ", which needs joints";
  for (const auto& n : best_list) msg += " " + n;
  if (!parents.empty()) {
    const SkeletonMapping m = map_skeleton(names, parents, pose);
    if (m.ok())
      if (auto r = resolve(m.profile, names)) return *r;
    msg += "; the automatic mapping is not sure of";
    for (const auto& u : m.unsure) msg += " [" + u + "]";
    msg += " (see `kinespec profile CLIP`)";
  }
  msg += "; give a mapping file with --profile FILE";
  throw std::runtime_error(msg);
}

ResolvedProfile detect_profile(const Skeleton& sk, const double* frame) {
  Pose pose;
  forward_kinematics(sk, frame, pose);
  return detect_profile(joint_names(sk), parent_indices(sk), &pose.positions);
}

}  // namespace kinespec::mocap
