// The automatic skeleton mapping (mocap/skeleton_map.hpp), the body height from segment lengths
// and the pelvis axes, on ../shared/bandai-1 (KINESPEC_BANDAI_DIR) and on a CMU skeleton renamed
// into the naming conventions people use.
#include <gtest/gtest.h>

#include <cstdlib>
#include <map>

#include "mocap/feature_input.hpp"
#include "mocap/skeleton_map.hpp"

namespace km = kinespec::mocap;

namespace {

std::string data_dir(const char* env, const char* fallback) {
  const char* e = std::getenv(env);
  return e ? e : fallback;
}
std::string cmu(const std::string& rel) {
  return data_dir("KINESPEC_CMU_DIR", KINESPEC_DEFAULT_CMU_DIR) + "/" + rel;
}
std::string bandai(const std::string& name) {
  return data_dir("KINESPEC_BANDAI_DIR", KINESPEC_DEFAULT_BANDAI_DIR) + "/data/" + name;
}

std::map<std::string, std::string> roles_of(const km::SkeletonProfile& p) {
  std::map<std::string, std::string> m;
  const auto& roles = km::profile_roles();
  for (std::size_t i = 0; i < 16; ++i) m[roles[i]] = p.major[i];
  m["pelvis"] = p.pelvis;
  m["left_hip"] = p.left_hip;
  m["right_hip"] = p.right_hip;
  m["spine"] = p.spine;
  return m;
}

// The clip's skeleton under other names, with the first frame as the pose (as load_clip does)
// or the rest pose.
km::SkeletonMapping map_clip(const km::Clip& c, const std::vector<std::string>& names,
                            bool rest_pose = false) {
  km::Pose pose;
  km::forward_kinematics(c.skeleton, rest_pose ? nullptr : c.values.data(), pose);
  return km::map_skeleton(names, km::parent_indices(c.skeleton), &pose.positions);
}

// cgspeed-mb's names as (side, part): LeftUpLeg -> (L, UpLeg), LHipJoint -> (L, HipJoint).
std::pair<char, std::string> side_and_part(const std::string& n) {
  if (n.rfind("Left", 0) == 0) return {'L', n.substr(4)};
  if (n.rfind("Right", 0) == 0) return {'R', n.substr(5)};
  if (n.size() > 1 && (n[0] == 'L' || n[0] == 'R') && std::isupper(static_cast<unsigned char>(n[1])))
    return {n[0], n.substr(1)};
  return {0, n};
}

}  // namespace

TEST(SkeletonMap, BandaiIsMappedByItsNames) {
  const auto lc = km::load_clip(bandai("dataset-1_walk_normal_001.bvh"));
  EXPECT_EQ(lc.profile.name, "auto-names");
  const auto m = map_clip(lc.clip, km::joint_names(lc.clip.skeleton));
  ASSERT_TRUE(m.ok());
  const auto r = roles_of(m.profile);
  const std::map<std::string, std::string> want = {
      {"left_shoulder", "UpperArm_L"}, {"right_shoulder", "UpperArm_R"}, {"left_elbow", "LowerArm_L"},
      {"right_elbow", "LowerArm_R"},   {"left_wrist", "Hand_L"},         {"right_wrist", "Hand_R"},
      {"left_fingers", "Hand_L_end"},  {"right_fingers", "Hand_R_end"},  {"left_knee", "LowerLeg_L"},
      {"right_knee", "LowerLeg_R"},    {"left_ankle", "Foot_L"},         {"right_ankle", "Foot_R"},
      {"left_toes", "Toes_L"},         {"right_toes", "Toes_R"},         {"neck", "Neck"},
      {"head", "Head"},                {"pelvis", "Hips"},               {"left_hip", "UpperLeg_L"},
      {"right_hip", "UpperLeg_R"},     {"spine", "Spine"}};
  EXPECT_EQ(r, want);
  // The hands' End Sites have no length in the file: load_clip put the fingers 0.6 forearm
  // lengths beyond the wrist (place_fingers); the file's skeleton is mapped alike
  EXPECT_EQ(km::role_joints(lc.profile),
            km::role_joints(*km::resolve(m.profile, km::joint_names(lc.clip.skeleton))));
  const km::Clip file = km::read_clip(bandai("dataset-1_walk_normal_001.bvh"));
  EXPECT_EQ(roles_of(map_clip(file, km::joint_names(file.skeleton)).profile), want);
  const auto& sk = lc.clip.skeleton;
  for (const std::string side : {"L", "R"}) {
    const auto& tip = sk.joints[std::size_t(sk.find("Hand_" + side + "_end"))];
    const auto& hand = sk.joints[std::size_t(sk.find("Hand_" + side))];
    EXPECT_NEAR((tip.offset - km::kFingersPerForearm * hand.offset).norm(), 0, 1e-12) << side;
    EXPECT_GT(tip.offset.norm(), 13);
  }
  // Its rest pose lies along +X; the pelvis joint's x runs up the spine: the body's axes (left,
  // up, forward) are -y, +x, +z of the joint.
  Eigen::Matrix3d axes;
  axes << 0, 1, 0, -1, 0, 0, 0, 0, 1;
  EXPECT_EQ(lc.pelvis_axes, axes);
  // segment lengths: legs 39.08 + 40.99, drop 2.19, trunk 15.74 + 8.99 + 16.38 + 6.46, crown 6.46
  EXPECT_NEAR(lc.body_height, 136.28, 0.01);
  // Its first frame: the head above the hips, the toes ahead of the ankles in the pelvis frame
  const auto in = km::feature_input(lc, km::PelvisOrientation::root_joint);
  EXPECT_GT(in.channels[3 * 15 + 1], 0.25);   // head 0.3 body heights above the pelvis
  EXPECT_LT(in.channels[3 * 10 + 1], -0.45);  // left ankle below
  EXPECT_GT(in.channels[3 * 0 + 0], 0.0);     // left shoulder on the left (+x)
  double toes_ahead = 0;  // over the clip the toes are ahead (+z) of the ankles
  for (std::size_t f = 0; f < in.frames; ++f)
    toes_ahead += in.channels[48 * f + 3 * 12 + 2] - in.channels[48 * f + 3 * 10 + 2];
  EXPECT_GT(toes_ahead / double(in.frames), 0.03);
  // the frame from the hips and spine positions agrees with R_pelvis * axes (to 1e-5: the file's
  // child position channels hold their offsets to about 1e-5 cm, not exactly)
  const auto by_points = km::feature_input(lc, km::PelvisOrientation::hips_and_spine);
  double worst = 0;
  for (std::size_t i = 0; i < in.channels.size(); ++i)
    worst = std::max(worst, std::abs(in.channels[i] - by_points.channels[i]));
  EXPECT_LT(worst, 1e-5);
}

TEST(SkeletonMap, EveryNamingConventionOfOneSkeleton) {
  const km::Clip c = km::read_clip(cmu("modern/05_04.bvh"));
  const auto names = km::joint_names(c.skeleton);
  const auto builtin = roles_of(*std::find_if(km::builtin_profiles().begin(), km::builtin_profiles().end(),
                                              [](const auto& p) { return p.name == "cgspeed-mb"; }));
  using Rename = std::string (*)(char, const std::string&);
  const std::vector<std::pair<const char*, Rename>> conventions = {
      {"mixamorig:LeftX", [](char s, const std::string& p) {
         return "mixamorig:" + std::string(s == 'L' ? "Left" : s == 'R' ? "Right" : "") + p; }},
      {"X_L", [](char s, const std::string& p) { return s ? p + "_" + s : p; }},
      {"x.l", [](char s, const std::string& p) {
         std::string l;
         for (char ch : p) l += char(std::tolower(static_cast<unsigned char>(ch)));
         return s ? l + "." + char(std::tolower(s)) : l; }},
      {"lX", [](char s, const std::string& p) { return s ? std::string(1, char(std::tolower(s))) + p : p; }},
      {"L_X", [](char s, const std::string& p) { return s ? std::string(1, s) + "_" + p : p; }},
      {"Skeleton 002_LX", [](char s, const std::string& p) {
         return "Skeleton 002_" + (s ? std::string(1, s) : "") + p; }},
  };
  for (const auto& [what, rename] : conventions) {
    std::vector<std::string> renamed;
    std::map<std::string, std::string> to_new;
    for (const auto& n : names) {
      const bool end = n.size() > 4 && n.compare(n.size() - 4, 4, "_end") == 0;
      const auto [s, p] = side_and_part(end ? n.substr(0, n.size() - 4) : n);
      renamed.push_back(rename(s, p) + (end ? "_end" : ""));
      to_new[n] = renamed.back();
    }
    const auto m = map_clip(c, renamed);
    ASSERT_TRUE(m.ok()) << what << ": " << (m.unsure.empty() ? "" : m.unsure[0]);
    EXPECT_EQ(m.method, "names") << what;
    auto want = builtin;
    for (auto& [role, joint] : want) joint = to_new[joint];
    EXPECT_EQ(roles_of(m.profile), want) << what << "\n" << m.to_profile_file();
  }
}

TEST(SkeletonMap, TopologyWhereNamesSayNothing) {
  const km::Clip c = km::read_clip(cmu("modern/05_04.bvh"));
  const auto names = km::joint_names(c.skeleton);
  std::vector<std::string> anon;
  for (std::size_t i = 0; i < names.size(); ++i)
    anon.push_back(std::string("j").append(std::to_string(i)));  // (g++ 12 warns on "j" + s)
  const auto m = map_clip(c, anon, /*rest_pose=*/true);  // the T-pose
  std::string why;
  for (const auto& u : m.unsure) why += u + "\n";
  ASSERT_TRUE(m.ok()) << why;
  EXPECT_EQ(m.method, "topology");
  auto r = roles_of(m.profile);
  auto want = roles_of(*std::find_if(km::builtin_profiles().begin(), km::builtin_profiles().end(),
                                     [](const auto& p) { return p.name == "cgspeed-mb"; }));
  for (auto& [role, joint] : want) joint = anon[std::size_t(c.skeleton.find(joint))];
  // the fingers: the hand's first joint on its largest branch (the profile names LFingers, one
  // joint further); every other role is the built-in profile's joint
  r.erase("left_fingers"), r.erase("right_fingers"), want.erase("left_fingers"), want.erase("right_fingers");
  EXPECT_EQ(r, want) << m.to_profile_file();
  // Without a pose the topology cannot be read: refused, with the roles named
  const auto blind = km::map_skeleton(anon, km::parent_indices(c.skeleton));
  EXPECT_FALSE(blind.ok());
  EXPECT_NE(blind.unsure.front().find("no joint is named"), std::string::npos);
}

TEST(SkeletonMap, SidesThatContradictTheGeometryAreRefused) {
  const km::Clip c = km::read_clip(bandai("dataset-1_walk_normal_001.bvh"));
  auto names = km::joint_names(c.skeleton);
  for (auto& n : names) {  // left and right swapped in the names only
    if (n.size() > 2 && n.compare(n.size() - 2, 2, "_L") == 0) n.back() = 'R';
    else if (n.size() > 2 && n.compare(n.size() - 2, 2, "_R") == 0) n.back() = 'L';
  }
  const auto m = map_clip(c, names);
  ASSERT_FALSE(m.ok());
  EXPECT_NE(m.unsure.front().find("lies on the right"), std::string::npos) << m.unsure.front();
}

// One skeleton written with three rest poses (its own, lying along +X; every bone turned its own
// way, an arbitrary pose; and the same turned as a whole): the body height from segment lengths
// is the same, where the rest pose's extent changes by far more.
TEST(SkeletonMap, BodyHeightWhateverTheRestPose) {
  const auto lc = km::load_clip(bandai("dataset-1_run_normal_001.bvh"));
  const int pelvis = lc.profile.pelvis;
  std::vector<double> extent;
  for (int k = 0; k < 3; ++k) {
    km::Clip rc = lc.clip;
    for (std::size_t j = 0; j < rc.skeleton.joints.size(); ++j) {
      auto& jt = rc.skeleton.joints[j];
      if (k >= 1 && jt.parent != pelvis)  // the pelvis' own children stay: the pelvis is rigid
        jt.offset = km::axis_rotation(int(j % 3), 17.0 * double(j)) * jt.offset;
      if (k == 2) jt.offset = km::axis_rotation(0, 90) * km::axis_rotation(1, 37) * jt.offset;
    }
    EXPECT_NEAR(km::body_height(rc.skeleton, lc.profile), lc.body_height, 1e-9) << k;
    extent.push_back(km::neutral_height(rc.skeleton));
  }
  EXPECT_GT(std::abs(extent[1] - extent[0]), 10.0);  // the poses do differ
  EXPECT_GT(std::abs(extent[2] - extent[1]), 10.0);
}

// The built-in profiles' heights from segment lengths lie within 2% of the rest-pose extent
// they had (the CMU skeletons' rest pose is standing).
TEST(SkeletonMap, BuiltinHeightsWithinTwoPercentOfTheRestExtent) {
  for (const char* rel : {"modern/05_04.bvh", "salsa/60_02.bvh", "walk/35_02.bvh", "walk/35_01.amc",
                          "salsa/60_01.amc", "alt/cgspeed/salsa/60_01.bvh"}) {
    const auto lc = km::load_clip(cmu(rel));
    const double rest = km::neutral_height(lc.clip.skeleton);
    EXPECT_NEAR(lc.body_height / rest, 1.0, 0.02) << rel << " " << lc.body_height << " " << rest;
    EXPECT_EQ(lc.pelvis_axes, Eigen::Matrix3d::Identity()) << rel;
  }
}
