#include "profile.hpp"

#include "skeleton_map.hpp"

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

namespace {
int index_of(const std::vector<std::string>& names, const std::string& n) {
  const auto it = std::find(names.begin(), names.end(), n);
  return it == names.end() ? -1 : int(it - names.begin());
}
std::vector<std::string> missing(const SkeletonProfile& p, const std::vector<std::string>& names) {
  std::vector<std::string> m;
  auto check = [&](const std::string& n) {
    if (index_of(names, n) < 0 && std::find(m.begin(), m.end(), n) == m.end()) m.push_back(n);
  };
  for (const auto& n : p.major) check(n);
  check(p.pelvis);
  check(p.left_hip);
  check(p.right_hip);
  check(p.spine);
  return m;
}
}  // namespace

std::optional<ResolvedProfile> resolve(const SkeletonProfile& p,
                                       const std::vector<std::string>& names) {
  if (!missing(p, names).empty()) return std::nullopt;
  ResolvedProfile r;
  r.name = p.name;
  for (std::size_t i = 0; i < p.major.size(); ++i) r.major[i] = index_of(names, p.major[i]);
  r.pelvis = index_of(names, p.pelvis);
  r.left_hip = index_of(names, p.left_hip);
  r.right_hip = index_of(names, p.right_hip);
  r.spine = index_of(names, p.spine);
  return r;
}

ResolvedProfile detect_profile(const std::vector<std::string>& names,
                               const std::vector<int>& parents,
                               const std::vector<Eigen::Vector3d>* pose) {
  std::string best, tried;
  std::size_t best_missing = std::numeric_limits<std::size_t>::max();
  std::vector<std::string> best_list;
  for (const auto& p : builtin_profiles()) {
    if (auto r = resolve(p, names)) return *r;
    const auto m = missing(p, names);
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
  Pose rest;
  forward_kinematics(sk, frame, rest);
  std::vector<int> parents;
  for (const auto& j : sk.joints) parents.push_back(j.parent);
  return detect_profile(joint_names(sk), parents, &rest.positions);
}

SkeletonProfile read_profile_file(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path + ": cannot open");
  SkeletonProfile p;
  p.name = "file:" + path;
  std::vector<std::string> roles(dsp::kMajorJointNames.begin(), dsp::kMajorJointNames.end());
  roles.insert(roles.end(), {"pelvis", "left_hip", "right_hip", "spine"});
  std::vector<std::string> value(roles.size());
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
  for (std::size_t i = 0; i < dsp::kMajorJoints; ++i) p.major[i] = value[i];
  p.pelvis = value[16];
  p.left_hip = value[17];
  p.right_hip = value[18];
  p.spine = value[19];
  return p;
}

std::vector<std::string> joint_names(const Skeleton& sk) {
  std::vector<std::string> n;
  for (const auto& j : sk.joints) n.push_back(j.name);
  return n;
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
