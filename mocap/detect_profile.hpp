#pragma once
/// \file detect_profile.hpp
/// Which profile a skeleton is read with, found from its joints alone: the built-in profiles
/// (profile.hpp) by name, then the automatic mapping (skeleton_map.hpp). Above both.

#include <Eigen/Core>
#include <string>
#include <vector>

#include "profile.hpp"
#include "skeleton.hpp"

namespace kinespec::mocap {

/// The first built-in profile whose every joint exists; else, given the parents, the mapping
/// map_skeleton() finds by itself (skeleton_map.hpp; `pose`, one position per joint, enables its
/// topology fallback). Throws std::runtime_error naming the closest built-in profile's missing
/// joints and the roles the automatic mapping was not sure of.
[[nodiscard]] ResolvedProfile detect_profile(const std::vector<std::string>& joint_names,
                                             const std::vector<int>& parents = {},
                                             const std::vector<Eigen::Vector3d>* pose = nullptr);
/// detect_profile for a skeleton, with one frame's channel values (or the neutral pose if null)
/// as the pose: a frame shows the body as it stands, where a rest pose may not (bandai-1's lies
/// along +X).
[[nodiscard]] ResolvedProfile detect_profile(const Skeleton& sk, const double* frame = nullptr);

}  // namespace kinespec::mocap
