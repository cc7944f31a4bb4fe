#pragma once
/// \file skeleton_map.hpp
/// The profile of a skeleton that no built-in profile names, found by itself: from the joint
/// names in the conventions people use (docs/capture.md, "Bring your own skeleton") and, where the names
/// do not say, from the topology and one pose. It refuses rather than guesses: a role that
/// neither way finds for certain is reported as unsure, with the reason.
///
/// By names: a name is cut to its last namespace part (`mixamorig:`, `Armature|`), a prefix
/// every joint shares (`Skeleton 002_`) is dropped, and the rest is split into words (camel
/// case, `_`, `.`, `-`, spaces, digits). A side is a first or last word `Left`/`L`/`l`/`Right`/
/// `R`/`r` (`LeftArm`, `L_Arm`, `lShldr`, `LUArm`, `Arm_L`, `arm.l`, `lhip`); the other words
/// name the part (UpperArm/Arm/UArm/Humerus/Shldr, ForeArm/LowerArm/Elbow, Hand/Wrist, UpLeg/
/// UpperLeg/Thigh/Hip, Leg/LowerLeg/Shin/Calf/Knee, Foot/Ankle, Toe/Toes/ToeBase/Ball, Shoulder/
/// Clavicle/Collar, Spine/Chest/Abdomen/Ab, Hips/Hip/Pelvis/Root, Neck, Head, and a middle
/// finger's base). Along each limb the roles must follow each other parent to child. No toe
/// joint: the foot's End Site; no finger joint: the wrist's End Site (one of no length too, which
/// load_clip then places: place_fingers), else the wrist again.
///
/// By topology (where names fail, given a pose): the pelvis is the joint nearest the root with
/// three branches of 3+ joints; the largest is the spine (it carries the arms and the head),
/// the other two the legs; the upper spine is the first joint on it with three such branches
/// again, the arms and the neck (the branch that continues the spine's direction). In a limb the
/// two longest adjacent segments are the upper and the lower limb (hip-knee-ankle,
/// shoulder-elbow-wrist), the next joint after the ankle is the toes, after the wrist the
/// fingers. Left is the side of up x forward, forward being where the toes point from the ankles.

#include <Eigen/Core>
#include <string>
#include <vector>

#include "profile.hpp"

namespace kinespec::mocap {

/// One role's choice and why it was made.
struct RoleChoice {
  std::string role;   ///< a role of the `--profile` file (dsp::kMajorJointNames, pelvis, ...)
  std::string joint;  ///< the joint chosen, empty if none
  std::string why;    ///< e.g. "name: 'LowerLeg_L' = side L + lowerleg"
};

struct SkeletonMapping {
  SkeletonProfile profile;          ///< complete when ok()
  std::vector<RoleChoice> roles;    ///< the 20 roles in profile_roles() order
  std::vector<std::string> unsure;  ///< "role: reason" for every role not found for certain
  std::string method;               ///< "names", "topology" or "" (not found)
  [[nodiscard]] bool ok() const noexcept { return unsure.empty(); }
  /// The mapping as a `--profile` file: `ROLE JOINT  # why` lines.
  [[nodiscard]] std::string to_profile_file() const;
};

/// Maps a skeleton given by its joint names and parents (parents precede children). `pose`,
/// if given, holds one position per joint (a frame or the neutral pose): it enables the
/// topology fallback, skips joints that coincide with their parent, and checks the sides the
/// names give against the geometry.
[[nodiscard]] SkeletonMapping map_skeleton(const std::vector<std::string>& names,
                                           const std::vector<int>& parents,
                                           const std::vector<Eigen::Vector3d>* pose = nullptr);

/// map_skeleton for a skeleton, with one frame's channel values (or its neutral pose if null)
/// as the pose.
[[nodiscard]] SkeletonMapping map_skeleton(const Skeleton& sk, const double* frame);

}  // namespace kinespec::mocap
