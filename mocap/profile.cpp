#include "profile.hpp"

#include <algorithm>
#include <fstream>
#include <limits>
#include <sstream>
#include <stdexcept>


namespace kinespec::mocap {

const std::vector<SkeletonProfile>& builtin_profiles() {
  // Order of `major`: L/R shoulder, L/R elbow, L/R wrist, L/R fingers, L/R knee, L/R ankle,
  // L/R toes, neck, head.
  static const std::vector<SkeletonProfile> all = {
      {"cmu-asf",
       {"lhumerus", "rhumerus", "lradius", "rradius", "lwrist", "rwrist", "lfingers", "rfingers",
        "ltibia", "rtibia", "lfoot", "rfoot", "ltoes", "rtoes", "lowerneck", "head"},
       "root",
       "lfemur",
       "rfemur",
       "upperback"},
      {"cgspeed-mb",
       {"LeftArm", "RightArm", "LeftForeArm", "RightForeArm", "LeftHand", "RightHand", "LFingers",
        "RFingers", "LeftLeg", "RightLeg", "LeftFoot", "RightFoot", "LeftToeBase", "RightToeBase",
        "Neck", "Head"},
       "Hips",
       "LeftUpLeg",
       "RightUpLeg",
       "Spine"},
      {"cgspeed-daz",
       {"lShldr", "rShldr", "lForeArm", "rForeArm", "lHand", "rHand", "lMid1", "rMid1", "lShin",
        "rShin", "lFoot", "rFoot", "lFoot_end", "rFoot_end", "neck", "head"},
       "hip",
       "lThigh",
       "rThigh",
       "chest"},
      {"smpl",
       {"lshoulder", "rshoulder", "lelbow", "relbow", "lwrist", "rwrist", "lwrist", "rwrist",
        "lknee", "rknee", "lankle", "rankle", "ltoe", "rtoe", "lowerneck", "upperneck"},
       "root",
       "lhip",
       "rhip",
       "upperback"},
      // Qualisys QTM's skeletons (Animation and Sports marker sets; HumanIK names), streamed by
      // `kinespec bridge qtm`: no finger segments, the hand stands for them (as smpl's wrist).
      {"qtm",
       {"LeftArm", "RightArm", "LeftForeArm", "RightForeArm", "LeftHand", "RightHand", "LeftHand",
        "RightHand", "LeftLeg", "RightLeg", "LeftFoot", "RightFoot", "LeftToeBase", "RightToeBase",
        "Neck", "Head"},
       "Hips",
       "LeftUpLeg",
       "RightUpLeg",
       "Spine"},
      // OptiTrack Motive's skeletons over NatNet (the conventional, baseline marker sets).
      {"optitrack",
       {"LUArm", "RUArm", "LFArm", "RFArm", "LHand", "RHand", "LHand", "RHand", "LShin", "RShin",
        "LFoot", "RFoot", "LToe", "RToe", "Neck", "Head"},
       "Hip",
       "LThigh",
       "RThigh",
       "Ab"},
  };
  return all;
}

const std::array<std::string, kProfileRoles>& profile_roles() {
  static const std::array<std::string, kProfileRoles> roles = [] {
    std::array<std::string, kProfileRoles> r;
    std::copy(dsp::kMajorJointNames.begin(), dsp::kMajorJointNames.end(), r.begin());
    r[16] = "pelvis", r[17] = "left_hip", r[18] = "right_hip", r[19] = "spine";
    return r;
  }();
  return roles;
}

namespace {
template <typename T, typename P>
std::array<T, kProfileRoles> joints_of(const P& p) {
  std::array<T, kProfileRoles> j;
  std::copy(p.major.begin(), p.major.end(), j.begin());
  j[16] = p.pelvis, j[17] = p.left_hip, j[18] = p.right_hip, j[19] = p.spine;
  return j;
}
template <typename P, typename T>
P profile_from(std::string name, const std::array<T, kProfileRoles>& j) {
  P p;
  p.name = std::move(name);
  std::copy(j.begin(), j.begin() + dsp::kMajorJoints, p.major.begin());
  p.pelvis = j[16], p.left_hip = j[17], p.right_hip = j[18], p.spine = j[19];
  return p;
}
}  // namespace

std::array<std::string, kProfileRoles> role_joints(const SkeletonProfile& p) {
  return joints_of<std::string>(p);
}
SkeletonProfile profile_of(std::string name, const std::array<std::string, kProfileRoles>& j) {
  return profile_from<SkeletonProfile>(std::move(name), j);
}
std::array<int, kProfileRoles> role_joints(const ResolvedProfile& p) { return joints_of<int>(p); }
ResolvedProfile resolved_of(std::string name, const std::array<int, kProfileRoles>& j) {
  return profile_from<ResolvedProfile>(std::move(name), j);
}

namespace {
int index_of(const std::vector<std::string>& names, const std::string& n) {
  const auto it = std::find(names.begin(), names.end(), n);
  return it == names.end() ? -1 : int(it - names.begin());
}
}  // namespace

std::vector<std::string> missing_joints(const SkeletonProfile& p,
                                        const std::vector<std::string>& names) {
  std::vector<std::string> m;
  for (const auto& n : role_joints(p))
    if (index_of(names, n) < 0 && std::find(m.begin(), m.end(), n) == m.end()) m.push_back(n);
  return m;
}

std::optional<ResolvedProfile> resolve(const SkeletonProfile& p,
                                       const std::vector<std::string>& names) {
  if (!missing_joints(p, names).empty()) return std::nullopt;
  std::array<int, kProfileRoles> j;
  const auto joints = role_joints(p);
  for (std::size_t i = 0; i < kProfileRoles; ++i) j[i] = index_of(names, joints[i]);
  return resolved_of(p.name, j);
}

SkeletonProfile read_profile_file(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path + ": cannot open");
  const auto& roles = profile_roles();
  std::array<std::string, kProfileRoles> value;
  std::string line;
  std::size_t n = 0;
  while (std::getline(in, line)) {
    ++n;
    std::istringstream is(line);
    std::string role, joint, extra;
    if (!(is >> role) || role[0] == '#') continue;
    const auto at = std::string(path) + ":" + std::to_string(n) + ": ";
    if (!(is >> joint)) throw std::runtime_error(at + "role '" + role + "' has no joint name");
    if (is >> extra) throw std::runtime_error(at + "expected 'ROLE JOINT', found more");
    const auto it = std::find(roles.begin(), roles.end(), role);
    if (it == roles.end()) throw std::runtime_error(at + "unknown role '" + role + "'");
    auto& slot = value[std::size_t(it - roles.begin())];
    if (!slot.empty()) throw std::runtime_error(at + "role '" + role + "' given twice");
    slot = joint;
  }
  for (std::size_t i = 0; i < roles.size(); ++i)
    if (value[i].empty()) throw std::runtime_error(path + ": role '" + roles[i] + "' is missing");
  return profile_of("file:" + path, value);
}

std::vector<std::string> joint_names(const Skeleton& sk) {
  std::vector<std::string> n;
  for (const auto& j : sk.joints) n.push_back(j.name);
  return n;
}

std::vector<int> parent_indices(const Skeleton& sk) {
  std::vector<int> p;
  for (const auto& j : sk.joints) p.push_back(j.parent);
  return p;
}

namespace {
// The length of the path from `from` down to its descendant `to`: their rest translations.
double path_length(const Skeleton& sk, int from, int to) {
  double len = 0;
  for (int j = to; j >= 0 && j != from; j = sk.joints[std::size_t(j)].parent)
    len += sk.joints[std::size_t(j)].offset.norm();
  return len;
}
// The head's own length: its End Site, or where it has none of any length (the SMPL-like
// skeleton's zero End Site; eyes as the head's children), the head joint's offset from its parent.
double crown(const Skeleton& sk, int head) {
  for (const auto& j : sk.joints)
    if (j.end_site && j.parent == head && j.offset.norm() > 0) return j.offset.norm();
  return sk.joints[std::size_t(head)].offset.norm();
}
}  // namespace

double body_height(const Skeleton& sk, const ResolvedProfile& p) {
  const int ankle[2] = {p.major[10], p.major[11]}, hip[2] = {p.left_hip, p.right_hip};
  const double leg =
      0.5 * (path_length(sk, hip[0], ankle[0]) + path_length(sk, hip[1], ankle[1]));
  Pose rest;  // the rest pose: only relative places within the pelvis are read from it
  forward_kinematics(sk, nullptr, rest);
  const auto at = [&](int j) { return rest.positions[std::size_t(j)]; };
  const Eigen::Vector3d up = at(p.spine) - at(p.pelvis);
  double drop = 0;
  if (up.norm() > 0) {
    const Eigen::Vector3d mid_hip = 0.5 * (at(hip[0]) + at(hip[1]));
    drop = std::max(0.0, -(mid_hip - at(p.pelvis)).dot(up.normalized()));
  }
  const int neck = p.major[14], head = p.major[15];
  const double trunk = path_length(sk, p.pelvis, neck) + path_length(sk, neck, head);
  return leg + drop + trunk + crown(sk, head);
}

void place_fingers(Skeleton& sk, const ResolvedProfile& p) noexcept {
  for (int side = 0; side < 2; ++side) {
    const int wrist = p.major[std::size_t(4 + side)], fingers = p.major[std::size_t(6 + side)];
    if (wrist < 0 || fingers < 0 || std::size_t(fingers) >= sk.joints.size()) continue;
    Joint& f = sk.joints[std::size_t(fingers)];
    if (!f.end_site || f.parent != wrist || f.offset.norm() > 0) continue;
    const Joint& w = sk.joints[std::size_t(wrist)];
    const bool turns = std::any_of(w.channels.begin(), w.channels.end(),
                                   [](Channel c) { return c >= Channel::x_rotation; });
    if (!turns || w.offset.norm() == 0) continue;
    // in the wrist's frame, along the forearm as the rest pose holds it (pre: ASF's bone axes)
    f.offset = kFingersPerForearm * (w.pre.transpose() * w.offset);
  }
}

double neutral_height(const Skeleton& sk, int up_axis) {
  Pose pose;
  forward_kinematics(sk, nullptr, pose);
  double lo = std::numeric_limits<double>::infinity(), hi = -lo;
  std::size_t top = 0;
  for (std::size_t i = 0; i < pose.positions.size(); ++i) {
    const auto& p = pose.positions[i];
    lo = std::min(lo, p[up_axis]);
    if (p[up_axis] >= hi) {  // on a tie the later point: an End Site after its joint
      hi = p[up_axis];
      top = i;
    }
  }
  // A skeleton whose top End Site has no length ends at its head joint (the SMPL-like files:
  // the head joint sits mid-head). Its crown is estimated one head-bone length higher (the
  // head joint's own offset from its parent, the neck): 0.087 m on the SMPL skeleton, which
  // brings its 1.575 m to 1.662 m, the 6% the other formats of the same takes show.
  const Joint& j = sk.joints[top];
  if (j.end_site && j.offset.norm() == 0 && j.parent >= 0 && !pose.positions.empty())
    hi += std::abs(sk.joints[std::size_t(j.parent)].offset[up_axis]);
  return hi - lo;
}

}  // namespace kinespec::mocap
