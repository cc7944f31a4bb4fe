#pragma once
/// \file profile.hpp
/// Skeleton profiles: which joints of a skeleton are the 16 major joints of METHOD.md and the
/// pelvis frame, for every skeleton convention in ../shared/cmu, detected from joint names, plus
/// user mapping files for other skeletons. The table in docs/capture.md documents each choice.

#include <array>
#include <optional>
#include <string>
#include <vector>

#include "dsp/pose.hpp"
#include "skeleton.hpp"

namespace kinespec::mocap {

/// Joint names for each role. Roles: the 16 major joints in dsp::kMajorJointNames order, then
/// pelvis (the frame origin), left_hip, right_hip, spine (a point above the pelvis on the spine;
/// these three build the frame when only positions are known).
struct SkeletonProfile {
  std::string name;
  std::array<std::string, dsp::kMajorJoints> major;
  std::string pelvis, left_hip, right_hip, spine;
};

/// A profile resolved against one skeleton: joint indices.
struct ResolvedProfile {
  std::string name;
  std::array<int, dsp::kMajorJoints> major{};
  int pelvis = -1, left_hip = -1, right_hip = -1, spine = -1;
};

/// The roles of a profile in their one order (a --profile file's, a description's
/// profile_joints): the 16 major joints, pelvis, left_hip, right_hip, spine.
inline constexpr std::size_t kProfileRoles = dsp::kMajorJoints + 4;
[[nodiscard]] const std::array<std::string, kProfileRoles>& profile_roles();
/// A profile's joints in role order, and back.
[[nodiscard]] std::array<std::string, kProfileRoles> role_joints(const SkeletonProfile& p);
[[nodiscard]] SkeletonProfile profile_of(std::string name,
                                         const std::array<std::string, kProfileRoles>& joints);
[[nodiscard]] std::array<int, kProfileRoles> role_joints(const ResolvedProfile& p);
[[nodiscard]] ResolvedProfile resolved_of(std::string name,
                                          const std::array<int, kProfileRoles>& joints);

/// The built-in profiles: cmu-asf, cgspeed-mb, cgspeed-daz, smpl, qtm, optitrack.
[[nodiscard]] const std::vector<SkeletonProfile>& builtin_profiles();

/// Resolves `p` against joint names; std::nullopt if a name is missing.
/// The joints of profile `p` that `joint_names` lacks, each once.
[[nodiscard]] std::vector<std::string> missing_joints(const SkeletonProfile& p,
                                                      const std::vector<std::string>& joint_names);
[[nodiscard]] std::optional<ResolvedProfile> resolve(const SkeletonProfile& p,
                                                     const std::vector<std::string>& joint_names);

/// Reads a mapping file: one `ROLE JOINT` pair per line ('#' comments), every role once.
/// Throws std::runtime_error "FILE:LINE: ...".
[[nodiscard]] SkeletonProfile read_profile_file(const std::string& path);

[[nodiscard]] std::vector<std::string> joint_names(const Skeleton& sk);
[[nodiscard]] std::vector<int> parent_indices(const Skeleton& sk);

/// The standing height of a skeleton from its segment lengths, whatever pose its channels
/// zero mean (a T-pose, an A-pose, bones along +X): with a segment's length that of a joint's
/// rest translation (its OFFSET), summed along the hierarchy,
///   H = leg + drop + trunk + crown
/// leg = hip to ankle (mean of the sides), drop = how far the mid-hip lies below the pelvis
/// along the pelvis-to-spine direction, trunk = pelvis to neck to head, crown = the head's own
/// length (its End Site, or where it has none of any length, the head joint's offset from its
/// parent, as neutral_height does). No term for the ankle's height above the sole: on the
/// skeletons of ../shared/cmu the chains' curvature makes up for it, and H lies within 2% of
/// their rest-pose extent (neutral_height; tested). 0 for a skeleton without length.
[[nodiscard]] double body_height(const Skeleton& sk, const ResolvedProfile& profile);

/// How far beyond the wrist the fingers role lies, in forearm lengths (elbow to wrist), where a
/// skeleton has no finger joint and its wrist's End Site has no length: where the CMU skeleton's
/// fingers joint lies (its lwrist and lhand bones against its lradius: (1.80 + 0.45) / 3.60).
inline constexpr double kFingersPerForearm = 0.6;

/// Gives the End Site of no length that a fingers role names a length: kFingersPerForearm times
/// its wrist's own offset (the forearm; in a BVH's rest pose the hand continues it), so the
/// wrist's rotation moves the fingers as it moves a hand. Without it a hand's turn (a wave, a
/// beckoning) is in the file, in the wrist's rotation channels, but in no joint's position
/// (bandai-1's hands end so). Only where the End Site's parent is the wrist role and has rotation
/// channels.
void place_fingers(Skeleton& sk, const ResolvedProfile& p) noexcept;

/// Standing height in the neutral pose (every channel zero): the extent of all joints, End
/// Sites included, along the up axis (Y for every file here). Where the highest point is an End
/// Site of zero length (the SMPL-like skeleton: its head ends at the head joint, mid-head), the
/// head bone's length along the up axis is added for the crown.
[[nodiscard]] double neutral_height(const Skeleton& sk, int up_axis = 1);

}  // namespace kinespec::mocap
