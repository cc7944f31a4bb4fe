// BVH and ASF/AMC readers, skeleton profiles and body height, on real CMU clips and on corrupted
// copies made here. KINESPEC_CMU_DIR overrides the location of ../shared/cmu.
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "dsp/clip_features.hpp"
#include "mocap/detect_profile.hpp"
#include "mocap/feature_input.hpp"
#include "mocap/readers.hpp"

namespace km = kinespec::mocap;
namespace fs = std::filesystem;

namespace {

std::string cmu_dir() {
  const char* env = std::getenv("KINESPEC_CMU_DIR");
  return env ? env : KINESPEC_DEFAULT_CMU_DIR;
}

std::string slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

class TempDir {
 public:
  TempDir() {
    path_ = fs::temp_directory_path() /
            ("kinespec_mocap_" + std::to_string(::getpid()) + "_" + std::to_string(counter_++));
    fs::create_directories(path_);
  }
  ~TempDir() { fs::remove_all(path_); }
  std::string write(const std::string& name, const std::string& text) const {
    const auto p = (path_ / name).string();
    std::ofstream(p, std::ios::binary) << text;
    return p;
  }

 private:
  fs::path path_;
  static inline int counter_ = 0;
};

// Expects a ParseError whose message contains every needle.
void expect_error(const std::function<void()>& f, std::initializer_list<std::string> needles) {
  try {
    f();
    ADD_FAILURE() << "no error";
  } catch (const km::ParseError& e) {
    for (const auto& n : needles)
      EXPECT_NE(std::string(e.what()).find(n), std::string::npos) << e.what() << " lacks " << n;
  }
}

const char* kSmallBvh =
    "HIERARCHY\r\nROOT Hips\r\n{\r\n\tOFFSET 0 0 0\r\n\tCHANNELS 6 Xposition Yposition Zposition "
    "Yrotation Xrotation Zrotation\r\n\tJOINT Arm\r\n\t{\r\n\t\tOFFSET 1 0 0\r\n"
    "\t\tCHANNELS 4 Xposition Zrotation Xrotation Yrotation\r\n\t\tEnd Site\r\n\t\t{\r\n"
    "\t\t\tOFFSET 0 2 0\r\n\t\t}\r\n\t}\r\n}\r\nMOTION\r\nFrames:\t2\r\nFrame Time: .0083333\r\n"
    "0 0 0 0 0 0 0 0 0 0\r\n1 2 3 0 0 90 0.5 90 0 0\r\n";

}  // namespace

// Channel orders, position channels on a non-root joint, End Sites, CRLF, tabs and a frame time
// written ".0083333": positions worked out by hand.
TEST(Bvh, SmallFileByHand) {
  const km::Clip c = km::parse_bvh(kSmallBvh, "small.bvh");
  ASSERT_EQ(c.skeleton.joints.size(), 3u);
  EXPECT_EQ(c.skeleton.joints[2].name, "Arm_end");
  EXPECT_TRUE(c.skeleton.joints[2].end_site);
  EXPECT_EQ(c.frames, 2u);
  EXPECT_NEAR(c.frame_time_s, 0.0083333, 1e-15);
  km::Pose pose;
  // A position channel is the joint's translation on its axis in place of the OFFSET's (as
  // Blender and MotionBuilder read it): Arm's Xposition 0 puts it at x = 0, not at the offset 1.
  km::forward_kinematics(c.skeleton, c.values.data(), pose);
  EXPECT_NEAR((pose.positions[1] - Eigen::Vector3d(0, 0, 0)).norm(), 0, 1e-12);
  EXPECT_NEAR((pose.positions[2] - Eigen::Vector3d(0, 2, 0)).norm(), 0, 1e-12);
  km::forward_kinematics(c.skeleton, c.values.data() + 10, pose);
  // Root at (1,2,3) rotated 90 deg about Z (its third channel). Arm's translation: Xposition
  // 0.5 in place of the offset's 1 -> (0.5,0,0) in the root frame -> (0,0.5,0) in the world.
  // Arm rotates 90 deg about Z: its End Site (0,2,0) -> (-2,0,0) in the root frame -> (0,-2,0)
  // in the world.
  EXPECT_TRUE(pose.positions[0].isApprox(Eigen::Vector3d(1, 2, 3)));
  EXPECT_NEAR((pose.positions[1] - Eigen::Vector3d(1, 2.5, 3)).norm(), 0, 1e-12);
  EXPECT_NEAR((pose.positions[2] - Eigen::Vector3d(1, 0.5, 3)).norm(), 0, 1e-12);
  // The neutral pose: rotations zero, every joint at its OFFSET.
  km::forward_kinematics(c.skeleton, nullptr, pose);
  EXPECT_NEAR((pose.positions[2] - Eigen::Vector3d(1, 2, 0)).norm(), 0, 1e-12);
}

// A file whose 6-channel joints carry their offsets in their position channels (bandai-1's
// form) gives exactly the positions of its 3-channel form.
TEST(Bvh, PositionChannelsEqualToOffsetsGiveTheThreeChannelForm) {
  const std::string three =
      "HIERARCHY\nROOT Hips\n{\nOFFSET 0 0 0\nCHANNELS 6 Xposition Yposition Zposition Zrotation "
      "Xrotation Yrotation\nJOINT Spine\n{\nOFFSET 0.5 10 -1\nCHANNELS 3 Zrotation Xrotation "
      "Yrotation\nJOINT Head\n{\nOFFSET 0 7 2\nCHANNELS 3 Zrotation Xrotation Yrotation\nEnd Site\n"
      "{\nOFFSET 0 3 0\n}\n}\n}\n}\nMOTION\nFrames: 2\nFrame Time: 0.0333333\n"
      "4 90 -2 10 20 30 -15 5 40 7 8 9\n-3 91 1 0 45 -60 33 -12 4 70 1 2\n";
  const std::string six =
      "HIERARCHY\nROOT Hips\n{\nOFFSET 0 0 0\nCHANNELS 6 Xposition Yposition Zposition Zrotation "
      "Xrotation Yrotation\nJOINT Spine\n{\nOFFSET 0.5 10 -1\nCHANNELS 6 Xposition Yposition "
      "Zposition Zrotation Xrotation Yrotation\nJOINT Head\n{\nOFFSET 0 7 2\nCHANNELS 6 Xposition "
      "Yposition Zposition Zrotation Xrotation Yrotation\nEnd Site\n{\nOFFSET 0 3 0\n}\n}\n}\n}\n"
      "MOTION\nFrames: 2\nFrame Time: 0.0333333\n"
      "4 90 -2 10 20 30 0.5 10 -1 -15 5 40 0 7 2 7 8 9\n-3 91 1 0 45 -60 0.5 10 -1 33 -12 4 0 7 2 70 1 2\n";
  const km::Clip a = km::parse_bvh(three, "three.bvh"), b = km::parse_bvh(six, "six.bvh");
  km::Pose pa, pb;
  for (std::size_t f = 0; f < 2; ++f) {
    km::forward_kinematics(a.skeleton, a.values.data() + f * 12, pa);
    km::forward_kinematics(b.skeleton, b.values.data() + f * 18, pb);
    for (std::size_t j = 0; j < 4; ++j) EXPECT_EQ(pa.positions[j], pb.positions[j]) << f << " " << j;
  }
  // the neutral pose of both is the hierarchy's: 0.5 + 10 + 7 + 3 up
  km::forward_kinematics(b.skeleton, nullptr, pb);
  EXPECT_NEAR((pb.positions[3] - Eigen::Vector3d(0.5, 20, 1)).norm(), 0, 1e-12);
}

TEST(Bvh, CorruptedCopiesGiveClearErrors) {
  const std::string good = kSmallBvh;
  // truncated MOTION data
  expect_error([&] { (void)km::parse_bvh(good.substr(0, good.rfind("1 2 3")), "t.bvh"); },
               {"t.bvh:", "ends after 1 of 2 frames"});
  // a wrong channel count on a line
  std::string s = good;
  s.replace(s.rfind("0 0\r\n"), 5, "0\r\n");
  expect_error([&] { (void)km::parse_bvh(s, "c.bvh"); },
               {"c.bvh:20:", "frame 2 has 9 values, expected 10"});
  s = good;
  s.replace(s.rfind("0 0\r\n"), 5, "0 0 7\r\n");
  expect_error([&] { (void)km::parse_bvh(s, "c.bvh"); }, {"c.bvh:20:", "more than 10"});
  // non-numeric token
  s = good;
  s.replace(s.find("0.5"), 3, "zz");
  expect_error([&] { (void)km::parse_bvh(s, "n.bvh"); }, {"n.bvh:20:", "'zz'", "channel value"});
  s = good;
  s.replace(s.find("OFFSET 1 0 0"), 12, "OFFSET 1 x 0");
  expect_error([&] { (void)km::parse_bvh(s, "o.bvh"); }, {"o.bvh:8:", "'x'", "OFFSET"});
  // zero frames
  s = good;
  s.replace(s.find("Frames:\t2"), 9, "Frames:\t0");
  expect_error([&] { (void)km::parse_bvh(s, "z.bvh"); }, {"z.bvh:", "frame count >= 1"});
  // unknown channel, missing brace, duplicate name
  s = good;
  s.replace(s.find("Xrotation Yrotation"), 9, "Wrotation");
  expect_error([&] { (void)km::parse_bvh(s, "u.bvh"); }, {"u.bvh:9:", "'Wrotation'"});
  s = good;
  s.replace(s.find("JOINT Arm"), 9, "JOINT Hips");
  expect_error([&] { (void)km::parse_bvh(s, "d.bvh"); }, {"'Hips' appears twice"});
  expect_error([&] { (void)km::parse_bvh("", "e.bvh"); }, {"e.bvh:1:", "HIERARCHY"});
  expect_error([&] { (void)km::read_bvh("/nonexistent/x.bvh"); },
               {"/nonexistent/x.bvh", "cannot open"});
}

TEST(Bvh, RealClipsOfEveryConventionAndProfiles) {
  struct Case {
    const char* file;
    const char* profile;
    std::size_t frames;
    double rate;
    double height_lo, height_hi;  // plausible standing height in file units
  };
  const Case cases[] = {
      {"modern/05_04.bvh", "cgspeed-mb", 1200, 120, 25, 34},    // ASF units (5.64 cm)
      {"salsa/60_02.bvh", "cgspeed-daz", 2102, 120, 140, 200},  // cm
      {"walk/35_02.bvh", "smpl", 102, 30, 1.3, 1.9},            // m
  };
  for (const Case& c : cases) {
    const auto lc = km::load_clip(cmu_dir() + "/" + c.file);
    EXPECT_EQ(lc.profile.name, c.profile) << c.file;
    EXPECT_EQ(lc.clip.frames, c.frames) << c.file;
    EXPECT_NEAR(lc.clip.rate_hz(), c.rate, 0.01) << c.file;
    const double h = km::neutral_height(lc.clip.skeleton);
    EXPECT_GT(h, c.height_lo) << c.file;
    EXPECT_LT(h, c.height_hi) << c.file;
  }
  // The SMPL-like skeleton ends at its head joint (a zero-length End Site, mid-head): its height
  // reached only that joint, 1.575318 m, 6% short; the crown is one head bone (upperneck's
  // offset, 0.088937 m up) higher.
  EXPECT_NEAR(km::neutral_height(km::load_clip(cmu_dir() + "/walk/35_02.bvh").clip.skeleton),
              1.575318 + 0.088937, 1e-6);
  // --rate-hz replaces the header's rate (the cgspeed salsa files say 120 Hz, captured at 60)
  EXPECT_NEAR(km::read_clip(cmu_dir() + "/salsa/60_02.bvh", 60.0).rate_hz(), 60.0, 1e-12);
}

TEST(AsfAmc, RealClipsAndCorruptedCopies) {
  const auto lc = km::load_clip(cmu_dir() + "/walk/35_01.amc");
  EXPECT_EQ(lc.profile.name, "cmu-asf");
  EXPECT_EQ(lc.clip.frames, 358u);
  const double h = km::neutral_height(lc.clip.skeleton);
  EXPECT_GT(h, 25);  // ASF units of 1/0.45 inch: ~30 for a 1.7 m person
  EXPECT_LT(h, 34);
  EXPECT_EQ(km::read_clip(cmu_dir() + "/salsa/60_01.amc", 60.0).frames, 2242u);

  TempDir tmp;
  const std::string asf = slurp(cmu_dir() + "/walk/35.asf");
  const std::string amc = slurp(cmu_dir() + "/walk/35_01.amc");
  const auto asf_path = tmp.write("35.asf", asf);
  // unknown bone in the AMC
  std::string a = amc;
  a.replace(a.find("lowerback"), 9, "lowerbeck");
  const auto bad_amc = tmp.write("35_90.amc", a);
  expect_error([&] { (void)km::read_clip(bad_amc); }, {"35_90.amc:6:", "unknown bone 'lowerbeck'"});
  // a wrong number of values for a bone
  a = amc;
  a.replace(a.find("rtibia 25.6934"), 14, "rtibia 25.6934 1");
  expect_error([&] { (void)km::read_clip(tmp.write("35_91.amc", a)); },
               {"35_91.amc:", "'rtibia' has 2 values, expected 1"});
  // non-numeric value
  a = amc;
  a.replace(a.find("11.505"), 6, "1l.505");
  expect_error([&] { (void)km::read_clip(tmp.write("35_92.amc", a)); },
               {"35_92.amc:6:", "'1l.505'"});
  // zero frames
  expect_error([&] { (void)km::read_clip(tmp.write("35_93.amc", ":FULLY-SPECIFIED\n:DEGREES\n")); },
               {"35_93.amc", "no frames"});
  // cyclic hierarchy: lfemur listed as a child of ltoes as well
  std::string s = asf;
  s.replace(s.find("lfoot ltoes"), 11, "lfoot ltoes\n    ltoes lfemur");
  tmp.write("35.asf", s);
  expect_error([&] { (void)km::read_clip(tmp.write("35_94.amc", amc)); },
               {"'lfemur' appears twice"});
  // missing parent: a bone in :hierarchy that is not in :bonedata
  s = asf;
  s.replace(s.find("lfoot ltoes"), 11, "lfoot ltoes\n    ghost lfoot");
  tmp.write("35.asf", s);
  expect_error([&] { (void)km::read_clip(tmp.write("35_95.amc", amc)); }, {"unknown bone 'ghost'"});
  // a bone not connected to the root
  s = asf;
  {
    const auto at = s.find("    lfoot ltoes");
    s.erase(at, s.find('\n', at) + 1 - at);
  }
  tmp.write("35.asf", s);
  expect_error([&] { (void)km::read_clip(tmp.write("35_96.amc", amc)); },
               {"'ltoes' is not connected"});
  // bad dof and non-numeric length
  s = asf;
  s.replace(s.find("dof rx ry rz"), 12, "dof rx qq rz");
  tmp.write("35.asf", s);
  expect_error([&] { (void)km::read_clip(tmp.write("35_97.amc", amc)); }, {"35.asf:", "'qq'"});
  s = asf;
  s.replace(s.find("length 7.41015"), 14, "length seven");
  tmp.write("35.asf", s);
  expect_error([&] { (void)km::read_clip(tmp.write("35_98.amc", amc)); }, {"35.asf:", "'seven'"});
  (void)asf_path;
}

TEST(Profiles, UnknownSkeletonAndMappingFile) {
  const km::Clip c = km::parse_bvh(kSmallBvh, "small.bvh");
  try {
    (void)km::detect_profile(km::joint_names(c.skeleton));
    FAIL();
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("--profile"), std::string::npos);
  }
  TempDir tmp;
  std::string map;
  for (const char* r : kinespec::dsp::kMajorJointNames) map += std::string(r) + " Arm_end\n";
  map += "pelvis Hips\nleft_hip Hips\nright_hip Arm\n";
  const auto incomplete = tmp.write("m.txt", map);
  EXPECT_THROW((void)km::read_profile_file(incomplete), std::runtime_error);  // spine missing
  const auto full = tmp.write("m2.txt", "# mine\n" + map + "spine Arm_end\n");
  const auto p = km::read_profile_file(full);
  const auto r = km::resolve(p, km::joint_names(c.skeleton));
  ASSERT_TRUE(r.has_value());
  EXPECT_EQ(r->pelvis, 0);
  EXPECT_EQ(r->major[15], 2);
  const auto dup = tmp.write("m3.txt", "head Arm\nhead Arm\n");
  try {
    (void)km::read_profile_file(dup);
    FAIL();
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("m3.txt:2: role 'head' given twice"), std::string::npos)
        << e.what();
  }
}

// The same performance captured by two systems (the original 120 Hz AMC and the 30 Hz AMASS
// refit of 35_01) gives nearly the same features: the pipeline is independent of skeleton,
// units and rate to within what the refit changes.
TEST(Features, SameClipTwoSkeletonsAgree) {
  kinespec::dsp::OfflineFilterSpec f;
  auto q = [&](const std::string& rel) {
    const auto lc = km::load_clip(cmu_dir() + "/" + rel);
    const auto in = km::feature_input(lc, km::PelvisOrientation::root_joint);
    return kinespec::dsp::clip_spectrum(in.channels, kinespec::dsp::kFeatureChannels, in.rate_hz, f)
        .features({});
  };
  const auto a = q("walk/35_01.amc");
  const auto b = q("alt/amass/walk/35_01.bvh");
  EXPECT_NEAR(a.q1, b.q1, 0.1);
  EXPECT_NEAR(a.qc, b.qc, 0.3);
}

// Reproducers of issue 11's reader defects, each found by hostile input.
TEST(Bvh, CountsAreBoundedByTheBytesPresent) {
  const std::string good = kSmallBvh;
  // 2^62 frames: frames x channels wrapped to a small allocation and the reader wrote past it
  std::string s = good;
  s.replace(s.find("Frames:\t2"), 9, "Frames:\t4611686018427388928");
  expect_error([&] { (void)km::parse_bvh(s, "w.bvh"); },
               {"w.bvh:", "Frames: 4611686018427388928 cannot fit", "bytes left"});
  // a frame count beyond any integer type (converting it to size_t was undefined)
  s = good;
  s.replace(s.find("Frames:\t2"), 9, "Frames:\t1e300");
  expect_error([&] { (void)km::parse_bvh(s, "f.bvh"); }, {"f.bvh:", "cannot fit"});
  // a small file claiming 10^8 frames allocated 4.7 GB before it found the data missing
  s = good;
  s.replace(s.find("Frames:\t2"), 9, "Frames:\t100000000");
  expect_error([&] { (void)km::parse_bvh(s, "a.bvh"); }, {"a.bvh:", "100000000 cannot fit"});
  // a count the data holds exactly is still read
  EXPECT_EQ(km::parse_bvh(good, "ok.bvh").frames, 2u);
}

// Joint names are checked for duplicates with a hash set: many joints, one repeated at the end.
TEST(Bvh, DuplicateNameAmongManyJoints) {
  std::string h = "HIERARCHY\nROOT r\n{\nOFFSET 0 0 0\nCHANNELS 3 Xposition Yposition Zposition\n";
  for (int i = 0; i < 20000; ++i) h += "JOINT j" + std::to_string(i) + "\n{\nOFFSET 0 1 0\n}\n";
  std::string dup =
      h + "JOINT j7\n{\nOFFSET 0 1 0\n}\n}\nMOTION\nFrames: 1\nFrame Time: 0.01\n0 0 0\n";
  expect_error([&] { (void)km::parse_bvh(dup, "m.bvh"); }, {"'j7' appears twice"});
  const std::string ok = h + "}\nMOTION\nFrames: 1\nFrame Time: 0.01\n0 0 0\n";
  EXPECT_EQ(km::parse_bvh(ok, "m.bvh").skeleton.joints.size(), 20001u);
}

// AMC frame numbers: LONG_MAX overflowed `expected + 1`; 20 digits failed as a bare "stol"
// without file or line.
TEST(AsfAmc, FrameNumbersOutOfRange) {
  TempDir tmp;
  tmp.write("35.asf", slurp(cmu_dir() + "/walk/35.asf"));
  const std::string amc = slurp(cmu_dir() + "/walk/35_01.amc");
  for (const std::string n : {"9223372036854775807", "12345678901234567890"}) {
    std::string a = amc;
    const auto at = a.find("\n1\r\n");
    ASSERT_NE(at, std::string::npos);
    a.replace(at, 4, "\n" + n + "\r\n");
    expect_error([&] { (void)km::read_clip(tmp.write("35_80.amc", a)); },
                 {"35_80.amc:", "frame number '" + n + "' is out of range"});
  }
}

// The capture systems' skeletons are recognised from their segment names: Qualisys QTM's
// (HumanIK names, no fingers: the hand stands for them) and OptiTrack Motive's; a cgspeed
// MotionBuilder skeleton, which shares most of QTM's names, stays cgspeed-mb (it has fingers).
TEST(Profiles, CaptureSystemSkeletonsAreDetected) {
  const std::vector<std::string> qtm{
      "Hips",         "Spine",     "Spine1",      "Spine2",      "Neck",          "Head",
      "LeftShoulder", "LeftArm",   "LeftForeArm", "LeftHand",    "RightShoulder", "RightArm",
      "RightForeArm", "RightHand", "LeftUpLeg",   "LeftLeg",     "LeftFoot",      "LeftToeBase",
      "RightUpLeg",   "RightLeg",  "RightFoot",   "RightToeBase"};
  const auto q = km::detect_profile(qtm);
  EXPECT_EQ(q.name, "qtm");
  EXPECT_EQ(qtm[std::size_t(q.major[6])], "LeftHand");  // fingers = the hand
  EXPECT_EQ(qtm[std::size_t(q.pelvis)], "Hips");
  const std::vector<std::string> motive{
      "Hip",   "Ab",    "Chest",     "Neck",   "Head",  "LShoulder", "LUArm",
      "LFArm", "LHand", "RShoulder", "RUArm",  "RFArm", "RHand",     "LThigh",
      "LShin", "LFoot", "LToe",      "RThigh", "RShin", "RFoot",     "RToe"};
  const auto m = km::detect_profile(motive);
  EXPECT_EQ(m.name, "optitrack");
  EXPECT_EQ(motive[std::size_t(m.spine)], "Ab");
  auto mb = qtm;
  mb.push_back("LFingers");
  mb.push_back("RFingers");
  EXPECT_EQ(km::detect_profile(mb).name, "cgspeed-mb");
}
