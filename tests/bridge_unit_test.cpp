// The bridges' protocol code without sockets: QTM's skeleton XML (flat and nested forms, the
// errors it names), data packets with an unknown component, NatNet's descriptions with every
// dataset type before the skeletons and its frames with both bone id forms, every datagram a
// real Motive sent (../shared/protocols/natnet-motive, KINESPEC_PROTOCOLS_DIR) read to its last
// byte with the values NatNet's SampleClient decodes, and the conversion of a system's skeleton
// into kinespec's axes (checked by rotating vectors with Eigen).
#include <gtest/gtest.h>
#include <sys/resource.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <map>
#include <sstream>
#include <string>

#include "bridge/capture_clock.hpp"
#include "bridge/frame_order.hpp"
#include "bridge/natnet.hpp"
#include "bridge/qtm.hpp"
#include "bridge/skeleton_stream.hpp"
#include "bridge/stream_ids.hpp"

namespace kb = kinespec::bridge;
namespace qtm = kinespec::bridge::qtm;
namespace nn = kinespec::bridge::natnet;

namespace {
template <class T>
void put(std::string& s, T v) {
  char b[sizeof v];
  std::memcpy(b, &v, sizeof v);
  s.append(b, sizeof v);
}
void put_str(std::string& s, const std::string& v) {
  s += v;
  s += '\0';
}
/// What parse_skeleton_parameters throws on `xml`, or "" if it reads it.
std::string error_of(const std::string& xml) {
  try {
    (void)qtm::parse_skeleton_parameters(xml);
  } catch (const std::runtime_error& e) {
    return e.what();
  }
  return {};
}
/// A skeleton XML of `skeletons` skeletons of `segments` chained segments each, in QTM 1.21's
/// nested-free form with a position per segment (about 90 bytes a segment).
std::string skeleton_xml(std::size_t skeletons, std::size_t segments) {
  std::string x = "<QTM_Parameters_Ver_1.25><Skeletons>";
  for (std::size_t k = 0; k < skeletons; ++k) {
    x += "<Skeleton Name=\"S" + std::to_string(k) + "\">";
    for (std::size_t i = 1; i <= segments; ++i)
      x += "<Segment Name=\"Seg" + std::to_string(i) + "\" ID=\"" + std::to_string(i) + "\"" +
           (i > 1 ? " Parent_ID=\"" + std::to_string(i - 1) + "\"" : std::string()) +
           "><Position X=\"0\" Y=\"0\" Z=\"0\"/></Segment>";
    x += "</Skeleton>";
  }
  return x + "</Skeletons></QTM_Parameters_Ver_1.25>";
}
long peak_rss_kb() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return u.ru_maxrss;
}
}  // namespace

TEST(QtmXml, FlatAndNestedSegments) {
  const auto flat = qtm::parse_skeleton_parameters(
      R"(<?xml version="1.0"?><QTM_Parameters_Ver_1.25><Skeletons><!-- two -->
      <Skeleton Name="A&amp;B"><Segment Name="Hips" ID="7"/><Segment Name="Spine" ID="9" Parent_ID="7">
      <Position X="1" Y="2" Z="3"/></Segment></Skeleton>
      <Skeleton Name='C'><Segment Name="Hips" ID="1"><Segment Name="LeftUpLeg" ID="2"><Segment Name="LeftLeg" ID="3"/></Segment>
      <Segment Name="Spine" ID="4"/></Segment></Skeleton></Skeletons></QTM_Parameters_Ver_1.25>)");
  ASSERT_EQ(flat.size(), 2u);
  EXPECT_EQ(flat[0].name, "A&B");
  ASSERT_EQ(flat[0].segments.size(), 2u);
  EXPECT_FALSE(flat[0].segments[0].parent_id);
  EXPECT_EQ(*flat[0].segments[1].parent_id, 7u);
  ASSERT_EQ(flat[1].segments.size(), 4u);  // nested: the enclosing segment is the parent
  EXPECT_EQ(*flat[1].segments[1].parent_id, 1u);
  EXPECT_EQ(*flat[1].segments[2].parent_id, 2u);
  EXPECT_EQ(*flat[1].segments[3].parent_id, 1u);
  EXPECT_NE(error_of(R"(<Skeleton><Segment Name="a" ID="1"/><Segment ID="1"/></Skeleton>)")
                .find("segment ID 1 twice"),
            std::string::npos);
  EXPECT_NE(error_of(R"(<Skeleton><Segment Name="a"/></Skeleton>)").find("has no ID"),
            std::string::npos);
  EXPECT_NE(error_of(R"(<Skeleton><Segment ID="-4"/></Skeleton>)").find("not a number"),
            std::string::npos);
  EXPECT_NE(error_of(R"(<Skeleton><Segment ID="4" Parent_ID="5"/></Skeleton>)").find("Parent_ID 5"),
            std::string::npos);
  EXPECT_NE(error_of(R"(<Skeleton><Segment ID="4")").find("byte 10"), std::string::npos);
}

TEST(QtmXml, DefinitionsAreCappedWhileRead) {
  // Issue 20: a 16 MiB definition (the packet cap) took 411 MB to read (every tag of the text
  // held at once) and had no cap on skeletons or segments.
  EXPECT_EQ(error_of(skeleton_xml(256, 60)), "");  // a big room: 256 skeletons with fingers
  EXPECT_EQ(qtm::parse_skeleton_parameters(skeleton_xml(2, qtm::kMaxSegmentsPerSkeleton))[1]
                .segments.size(),
            qtm::kMaxSegmentsPerSkeleton);
  EXPECT_NE(error_of(skeleton_xml(1, qtm::kMaxSegmentsPerSkeleton + 1))
                .find("skeleton 'S0' has more than 1024 segments"),
            std::string::npos);
  EXPECT_NE(
      error_of(skeleton_xml(qtm::kMaxDefinedSkeletons + 1, 0)).find("more than 4096 skeletons"),
      std::string::npos);
  std::string huge = skeleton_xml(200, 1000);  // 200,000 segments
  ASSERT_GT(huge.size(), 16'000'000u);
  const long before_kb = peak_rss_kb();
  EXPECT_NE(error_of(huge).find("past 65536 segments"), std::string::npos);
  if (!std::getenv("KINESPEC_SANITIZED")) {  // (the sanitizers' allocator keeps its own memory)
    EXPECT_LT(peak_rss_kb() - before_kb, 48 * 1024) << "peak RSS grew while reading 16 MB";
  }
}

TEST(QtmData, SkeletonsAfterAnUnknownComponentAndTruncations) {
  std::string skel;
  put<std::uint32_t>(skel, 1);  // skeletons
  put<std::uint32_t>(skel, 2);  // segments
  for (std::uint32_t id : {5u, 6u}) {
    put(skel, id);
    for (float v : {1.f * id, 2.f, 3.f, 0.f, 0.f, 0.f, 1.f}) put(skel, v);
  }
  std::string p;
  put<std::uint64_t>(p, 123456);
  put<std::uint32_t>(p, 42);
  put<std::uint32_t>(p, 2);
  put<std::uint32_t>(p, 12);  // an unknown component of 12 bytes
  put<std::uint32_t>(p, 99);
  put<std::uint32_t>(p, 0xdeadbeef);
  put<std::uint32_t>(p, std::uint32_t(8 + skel.size()));
  put<std::uint32_t>(p, qtm::kSkeletonComponent);
  p += skel;
  qtm::DataFrame f;
  ASSERT_TRUE(qtm::parse_data(p, f));
  EXPECT_EQ(f.frame_number, 42u);
  EXPECT_EQ(f.timestamp_us, 123456u);
  ASSERT_EQ(f.skeletons.size(), 1u);
  ASSERT_EQ(f.skeletons[0].size(), 2u);
  EXPECT_EQ(f.skeletons[0][1].id, 6u);
  EXPECT_EQ(f.skeletons[0][1].position[0], 6.f);
  for (std::size_t cut = 1; cut < p.size(); cut += 7)
    EXPECT_FALSE(qtm::parse_data(std::string_view(p).substr(0, p.size() - cut), f)) << cut;
  qtm::PacketReader r;
  r.append(qtm::encode_packet(qtm::PacketType::data, p).substr(0, 20));
  EXPECT_FALSE(r.next());  // not whole yet
  r.append(qtm::encode_packet(qtm::PacketType::data, p).substr(20));
  const auto packet = r.next();
  ASSERT_TRUE(packet);
  EXPECT_EQ(packet->payload, p);
  r.append(std::string("\x03\x00\x00\x00\x03\x00\x00\x00", 8));  // a size below the header
  EXPECT_FALSE(r.next());
  EXPECT_NE(r.broken().find("framing is lost"), std::string::npos);
}

// Z up -> Y up: positions (x, y, z) -> (x, z, -y); an orientation R becomes C R C^T applied
// to converted vectors, i.e. q' = c q c* with c the rotation of -90 degrees about X.
TEST(SkeletonStream, AxesParentsFirstAndBodyHeight) {
  const std::vector<kb::SegmentDef> segs = {
      {30, "Head", 20}, {10, "Hips", std::nullopt}, {20, "Neck", 10}, {40, "LeftFoot", 10}};
  kb::SkeletonStream s("dancer", 7, 100.0, "test", segs, kb::AxisConversion{0.001, true});
  const auto& info = s.info();
  ASSERT_EQ(info.joint_names, (std::vector<std::string>{"Hips", "Neck", "LeftFoot", "Head"}));
  EXPECT_EQ(info.parents, (std::vector<int>{-1, 0, 0, 1}));
  const Eigen::Quaternionf yaw(
      Eigen::AngleAxisf(0.7f, Eigen::Vector3f::UnitZ()));  // about QTM's up
  std::vector<kb::SegmentSample> f(4);
  const float pos[4][3] = {{100, 200, 1000}, {100, 200, 1500}, {100, 200, 50}, {100, 200, 1650}};
  const std::uint32_t ids[4] = {10, 20, 40, 30};
  for (int k = 0; k < 4; ++k) {
    f[std::size_t(k)].id = ids[k];
    std::memcpy(f[std::size_t(k)].position, pos[k], sizeof pos[k]);
    const float q[4] = {yaw.x(), yaw.y(), yaw.z(), yaw.w()};
    std::memcpy(f[std::size_t(k)].rotation, q, sizeof q);
  }
  kinespec::stream::FrameData out;
  ASSERT_TRUE(s.frame(f, 5, 0, out));
  EXPECT_FLOAT_EQ(out.positions[0], 0.1f);  // Hips: (0.1, 1.0, -0.2) m
  EXPECT_FLOAT_EQ(out.positions[1], 1.0f);
  EXPECT_FLOAT_EQ(out.positions[2], -0.2f);
  // height: feet 0.05 m to head 1.65 m, plus the head's bone (neck 1.5 -> head 1.65)
  EXPECT_NEAR(info.body_height, 1.6 + 0.15, 1e-6);
  const auto& q = *out.root_orientation;  // w, x, y, z
  const Eigen::Quaternionf qk(q[0], q[1], q[2], q[3]);
  const Eigen::Matrix3f C = Eigen::AngleAxisf(-float(M_PI / 2), Eigen::Vector3f::UnitX()).matrix();
  for (const Eigen::Vector3f& v : {Eigen::Vector3f(1, 0, 0), Eigen::Vector3f(0, 1, 0)})
    EXPECT_LT((qk * (C * v) - C * (yaw * v)).norm(), 1e-6f);
  EXPECT_NEAR(std::abs(qk.norm()), 1.0, 1e-6);
  EXPECT_LT((qk * Eigen::Vector3f::UnitY() - Eigen::Vector3f::UnitY()).norm(), 1e-6f)
      << "a turn about QTM's up axis is a turn about kinespec's";
  f[2].id = 99;
  EXPECT_FALSE(s.frame(f, 6, 0, out));  // an undefined segment
  EXPECT_THROW(kb::SkeletonStream("x", 1, 100, "", {{1, "a", 2}, {2, "b", 1}}, {}),
               std::invalid_argument);  // no root (a cycle)
}

// QTM's `Skeleton` without `:global`: every segment relative to its parent. The stream composes
// world positions that equal Eigen's composition of the same transforms (served as world
// positions to a second stream) to 1e-4 mm, for a skeleton with branches and segments listed
// children first, with rotations of every size.
TEST(SkeletonStream, LocalSegmentsComposeToWorld) {
  const std::vector<kb::SegmentDef> segs = {
      {5, "LeftFoot", 4}, {4, "LeftLeg", 3}, {3, "LeftUpLeg", 1}, {1, "Hips", std::nullopt},
      {2, "Spine", 1},    {6, "Head", 2},    {7, "RightUpLeg", 1}};
  kb::SkeletonStream local("l", 1, 100, "", segs, {0.001, true}),
      world("w", 1, 100, "", segs, {0.001, true});
  local.set_local(true);
  std::srand(7);
  std::map<std::uint32_t, Eigen::Isometry3d> pose;  // world transform of each segment
  std::vector<kb::SegmentSample> in_local, in_world;
  for (const std::uint32_t id : {1u, 2u, 3u, 4u, 5u, 6u, 7u}) {  // parents first
    const auto& def = *std::find_if(segs.begin(), segs.end(), [&](auto& d) { return d.id == id; });
    const Eigen::Quaterniond r = Eigen::Quaterniond::UnitRandom();
    const Eigen::Vector3d t =
        Eigen::Vector3d::Random() * 400 + Eigen::Vector3d(0, 0, id == 1 ? 900 : 0);
    Eigen::Isometry3d l = Eigen::Isometry3d::Identity();
    l.linear() = r.toRotationMatrix();
    l.translation() = t;
    pose[id] = def.parent_id ? pose[*def.parent_id] * l : l;
    const Eigen::Quaterniond wq(pose[id].linear());
    kb::SegmentSample a{id,
                        {float(t.x()), float(t.y()), float(t.z())},
                        {float(r.x()), float(r.y()), float(r.z()), float(r.w())}};
    const Eigen::Vector3d p = pose[id].translation();
    kb::SegmentSample b{id,
                        {float(p.x()), float(p.y()), float(p.z())},
                        {float(wq.x()), float(wq.y()), float(wq.z()), float(wq.w())}};
    in_local.push_back(a);
    in_world.push_back(b);
  }
  kinespec::stream::FrameData a, b;
  ASSERT_TRUE(local.frame(in_local, 0, 0, a));
  ASSERT_TRUE(world.frame(in_world, 0, 0, b));
  ASSERT_EQ(a.positions.size(), b.positions.size());
  for (std::size_t k = 0; k < a.positions.size(); ++k)
    EXPECT_NEAR(a.positions[k], b.positions[k], 1e-7) << k;  // metres: 1e-4 mm
  double dot = 0;                                            // the same rotation (q and -q are)
  for (std::size_t k = 0; k < 4; ++k) dot += (*a.root_orientation)[k] * (*b.root_orientation)[k];
  EXPECT_NEAR(std::abs(dot), 1.0, 1e-6);
  EXPECT_NEAR(local.info().body_height, world.info().body_height, 1e-6);
  in_local[3].rotation[0] = NAN;  // any segment's orientation is needed
  EXPECT_FALSE(local.frame(in_local, 1, 0, a));
}

TEST(NatNet, DescriptionsOfEveryTypeAndFrames) {
  std::string d;
  put<std::int32_t>(d, 6);
  put<std::int32_t>(d, 0);  // marker set
  put_str(d, "all");
  put<std::int32_t>(d, 1);
  put_str(d, "m");
  put<std::int32_t>(d, 1);  // rigid body with 1 marker
  put_str(d, "wand");
  for (int k = 0; k < 5; ++k) put<std::int32_t>(d, 0);
  put<std::int32_t>(d, 1);
  for (int k = 0; k < 4; ++k) put<std::int32_t>(d, 0);
  put<std::int32_t>(d, 3);  // force plate with 2 channels
  put<std::int32_t>(d, 1);
  put_str(d, "FP1");
  d.append(4 * (2 + 3 + 144 + 12) + 8, '\0');
  put<std::int32_t>(d, 2);
  put_str(d, "Fx");
  put_str(d, "Fy");
  put<std::int32_t>(d, 4);  // device with 1 channel
  put<std::int32_t>(d, 2);
  put_str(d, "emg");
  put_str(d, "s/n");
  put<std::int64_t>(d, 0);
  put<std::int32_t>(d, 1);
  put_str(d, "ch");
  put<std::int32_t>(d, 5);  // camera
  put_str(d, "cam");
  d.append(28, '\0');
  put<std::int32_t>(d, 2);  // skeleton
  put_str(d, "Dancer");
  put<std::int32_t>(d, 3);
  put<std::int32_t>(d, 2);
  // bones as Motive sends them: rigid-body descriptions, named with the skeleton's prefix
  // (the first without it), each with its markers (the second with two)
  for (auto [name, id, parent, markers] :
       {std::tuple{"Hip", 1, 0, 0}, std::tuple{"Dancer_Ab", 2, 1, 2}}) {
    put_str(d, name);
    put<std::int32_t>(d, id);
    put<std::int32_t>(d, parent);
    d.append(12, '\0');
    put<std::int32_t>(d, markers);
    d.append(std::size_t(markers) * 16, '\x01');
  }
  std::size_t read = 0;
  const auto defs = nn::parse_model_def(d, {3, 1}, &read);
  EXPECT_EQ(read, d.size());
  ASSERT_EQ(defs.size(), 1u);
  EXPECT_EQ(defs[0].name, "Dancer");
  EXPECT_EQ(defs[0].id, 3);
  ASSERT_EQ(defs[0].bones.size(), 2u);
  EXPECT_EQ(defs[0].bones[0].name, "Hip");
  EXPECT_EQ(defs[0].bones[1].name, "Ab");
  EXPECT_FALSE(defs[0].bones[0].parent_id);
  EXPECT_EQ(*defs[0].bones[1].parent_id, 1u);
  EXPECT_EQ(nn::bone_name("Dancer", "Dancer_"), "Dancer_");  // nothing would be left
  EXPECT_EQ(nn::bone_name("Dancer", "DancerHip"), "DancerHip");
  EXPECT_THROW((void)nn::parse_model_def(d.substr(0, d.size() - 5), {3, 1}), std::runtime_error);
  EXPECT_THROW((void)nn::parse_model_def(d, {4, 1}), std::runtime_error);  // not read

  std::string f;
  put<std::int32_t>(f, 77);  // frame number
  put<std::int32_t>(f, 0);   // marker sets
  put<std::int32_t>(f, 0);   // legacy markers
  put<std::int32_t>(f, 0);   // rigid bodies
  put<std::int32_t>(f, 1);   // skeletons
  put<std::int32_t>(f, 3);
  put<std::int32_t>(f, 2);
  for (std::int32_t id : {3 << 16 | 1, 2}) {  // both id forms
    put(f, id);
    for (float v : {0.5f, 1.f, 0.f, 0.f, 0.f, 0.f, 1.f, 0.001f}) put(f, v);
    put<std::int16_t>(f, 1);
  }
  put<std::int32_t>(f, 0);   // labeled markers
  put<std::int32_t>(f, 0);   // force plates
  put<std::int32_t>(f, 0);   // devices
  put<std::uint64_t>(f, 0);  // timecode
  put<double>(f, 12.5);
  nn::Frame fr;
  ASSERT_TRUE(nn::parse_frame(f, {3, 1}, fr));
  EXPECT_EQ(fr.frame_number, 77u);
  EXPECT_EQ(fr.timestamp_s, 12.5);
  ASSERT_EQ(fr.skeletons.size(), 1u);
  EXPECT_EQ(fr.skeletons[0].bones[0].id, 1u);
  EXPECT_EQ(fr.skeletons[0].bones[1].id, 2u);
  EXPECT_TRUE(nn::parse_frame(f.substr(0, f.size() - 8), {3, 1}, fr));  // the skeletons count
  EXPECT_TRUE(std::isnan(fr.timestamp_s));                              // its timestamp cut off
  EXPECT_FALSE(nn::parse_frame(f.substr(0, 40), {3, 1}, fr));           // the bones cut off
  std::string why;
  EXPECT_FALSE(nn::split(nn::encode(nn::Message::frame_of_data, f) + "x", why));
  EXPECT_NE(why.find("says its payload"), std::string::npos);
}

namespace {
std::string motive_file(const std::string& name) {
  const char* env = std::getenv("KINESPEC_PROTOCOLS_DIR");
  const std::string path =
      std::string(env && *env ? env : KINESPEC_DEFAULT_PROTOCOLS_DIR) + "/natnet-motive/" + name;
  std::ifstream in(path, std::ios::binary);
  if (!in) ADD_FAILURE() << "cannot read " << path;
  std::ostringstream b;
  b << in.rdbuf();
  return b.str();
}
nn::Datagram split_ok(const std::string& bytes) {
  std::string why;
  const auto m = nn::split(bytes, why);
  EXPECT_TRUE(m) << why;
  return m.value_or(nn::Datagram{nn::Message::unrecognized_request, {}});
}
/// (a Datagram's payload is a view: the bytes must outlive it)
/// The UDP payloads of a pcapng capture (Ethernet, IPv4, UDP), in order.
std::vector<std::string> udp_payloads(const std::string& pcap) {
  std::vector<std::string> out;
  for (std::size_t at = 0; at + 12 <= pcap.size();) {
    std::uint32_t type = 0, length = 0, captured = 0;
    std::memcpy(&type, pcap.data() + at, 4);
    std::memcpy(&length, pcap.data() + at + 4, 4);
    if (length < 12 || at + length > pcap.size()) break;
    if (type == 6 && length >= 28) {  // an enhanced packet block
      std::memcpy(&captured, pcap.data() + at + 20, 4);
      const std::string_view p(pcap.data() + at + 28, std::min<std::size_t>(captured, length - 28));
      if (p.size() > 42 && p[12] == 0x08 && p[13] == 0x00 && p[23] == 17) {  // IPv4, UDP
        const std::size_t udp = 14 + std::size_t(p[14] & 0x0f) * 4;
        const std::size_t len = (std::uint8_t(p[udp + 4]) << 8) | std::uint8_t(p[udp + 5]);
        if (len >= 8 && udp + len <= p.size()) out.emplace_back(p.substr(udp + 8, len - 8));
      }
    }
    at += length;
  }
  return out;
}
}  // namespace

TEST(NatNetMotive, SkeletonDescriptionReadToItsLastByte) {
  const std::string bytes = motive_file("modeldef_packet_skeleton_v3.bin");
  const auto m = split_ok(bytes);
  ASSERT_EQ(m.id, nn::Message::model_def);
  std::size_t read = 0;
  const auto defs = nn::parse_model_def(m.payload, {3, 0}, &read);
  EXPECT_EQ(read, m.payload.size());
  ASSERT_EQ(defs.size(), 1u);
  EXPECT_EQ(defs[0].name, "Skeleton 002");
  EXPECT_EQ(defs[0].id, 3);
  std::vector<std::string> names;
  for (const auto& b : defs[0].bones) names.push_back(b.name);
  EXPECT_EQ(names, (std::vector<std::string>{
                       "Hip",   "Ab",    "Chest",     "Neck",  "Head",  "LShoulder", "LUArm",
                       "LFArm", "LHand", "RShoulder", "RUArm", "RFArm", "RHand",     "LThigh",
                       "LShin", "LFoot", "RThigh",    "RShin", "RFoot", "LToe",      "RToe"}));
  // parents as Motive gives them: the toes come last and hang from the feet (ids 16 and 20)
  EXPECT_FALSE(defs[0].bones[0].parent_id);
  EXPECT_EQ(*defs[0].bones[19].parent_id, 16u);
  EXPECT_EQ(*defs[0].bones[20].parent_id, 20u);
  // a skeleton stream is made of it, parents first
  const kb::SkeletonStream s("q", 1, 120, "", defs[0].bones, {1.0, false});
  EXPECT_EQ(s.info().joint_names.size(), 21u);
}

TEST(NatNetMotive, EveryCapturedDatagramDecodes) {
  std::string why;
  const auto info =
      nn::parse_server_info(split_ok(motive_file("serverinfo_packet_v3.bin")).payload, why);
  ASSERT_TRUE(info) << why;
  EXPECT_EQ(info->name, "Motive");
  EXPECT_EQ(info->version().major, 3);
  EXPECT_TRUE(nn::supported(info->version()));
  const std::string bodies = motive_file("modeldef_packet_v3.bin");  // a rigid body, marker sets
  std::size_t read = 0;
  EXPECT_TRUE(nn::parse_model_def(split_ok(bodies).payload, info->version(), &read).empty());
  EXPECT_EQ(read, split_ok(bodies).payload.size());
  // mocapframe_packet_v3: the values python_natnet's tests check against NatNet's SampleClient
  nn::Frame f;
  const std::string frame_bytes = motive_file("mocapframe_packet_v3.bin");
  const auto frame = split_ok(frame_bytes);
  ASSERT_EQ(frame.id, nn::Message::frame_of_data);
  const auto parsed = nn::parse_frame(frame.payload, info->version(), f);
  ASSERT_TRUE(parsed) << parsed.error();
  EXPECT_EQ(f.frame_number, 162734u);
  EXPECT_TRUE(f.skeletons.empty());
  EXPECT_NEAR(f.timestamp_s, 1356.117, 1e-3);
  EXPECT_EQ(f.mid_exposure, 1416497730518u);
  EXPECT_EQ(f.transmit, 1416497748722u);
  EXPECT_EQ(f.bytes_read, frame.payload.size());
  const std::string occluded_bytes = motive_file("mocapframe_packet_occluded_v3.bin");
  const auto occluded = split_ok(occluded_bytes);
  ASSERT_TRUE(nn::parse_frame(occluded.payload, info->version(), f));
  EXPECT_EQ(f.bytes_read, occluded.payload.size());
  for (const char* name :
       {"connect_packet_v3.bin", "discovery_packet_v3.bin", "echorequest_packet_v3.bin",
        "echoresponse_packet_v3.bin", "requestmodeldef_packet_v3.bin"})
    (void)split_ok(motive_file(name));
}

TEST(NatNetMotive, AWholeCapturedSessionDecodes) {
  const auto payloads = udp_payloads(motive_file("traffic.pcapng"));
  ASSERT_GT(payloads.size(), 500u);
  std::optional<nn::ServerInfo> info;
  std::size_t frames = 0, descriptions = 0;
  std::int64_t last = -1;
  double last_t = -1;
  nn::Frame f;
  for (const auto& p : payloads) {
    const auto m = split_ok(p);
    std::string why;
    if (m.id == nn::Message::server_info) info = nn::parse_server_info(m.payload, why);
    if (!info) continue;
    if (m.id == nn::Message::model_def) {
      std::size_t read = 0;
      (void)nn::parse_model_def(m.payload, info->version(), &read);
      EXPECT_EQ(read, m.payload.size());
      ++descriptions;
    } else if (m.id == nn::Message::frame_of_data) {
      ASSERT_TRUE(nn::parse_frame(m.payload, info->version(), f));
      EXPECT_EQ(f.bytes_read, m.payload.size()) << "frame " << f.frame_number;
      EXPECT_GT(std::int64_t(f.frame_number), last);
      EXPECT_GT(f.timestamp_s, last_t);
      EXPECT_GE(f.transmit, f.mid_exposure);
      last = f.frame_number, last_t = f.timestamp_s;
      ++frames;
    }
  }
  EXPECT_EQ(descriptions, 1u);
  EXPECT_EQ(frames, 518u);
}

// A system's timestamps keep their own spacing on this machine's clock: the offset is taken at
// the first frame of a session, whatever the later frames' arrival jitter, and again after reset().
TEST(CaptureClock, OffsetFromTheFirstFrameOfASession) {
  kb::CaptureClock c;
  EXPECT_EQ(c.local(1'000'000, 5'000'000'000), 5'000'000'000u);
  EXPECT_EQ(c.local(9'333'333, 5'020'000'000), 5'008'333'333u);  // arrived 11.7 ms late: kept
  EXPECT_EQ(c.local(500'000, 4'999'000'000), 4'999'500'000u);    // before the first: still spaced
  c.reset();
  EXPECT_EQ(c.local(0, 7'000'000'000), 7'000'000'000u);
}

TEST(StreamIds, SanitisedAndBounded) {
  EXPECT_EQ(kb::stream_id_of("q_", "Skeleton 002"), "q_Skeleton_002");
  EXPECT_EQ(kb::stream_id_of("", "a.b:c-d_e/f"), "a.b:c-d_e_f");
  EXPECT_EQ(kb::stream_id_of("", std::string(100, 'x')).size(), 64u);
  EXPECT_EQ(kb::stream_id_of("", ""), "skeleton");
}

// One swapped pair of datagrams used to restart every performer of a bridge (a new session for
// every frame number lower than the last), and numbers that went back and forth a restart at
// every frame. FrameOrder takes the frames the node's SequenceTracker would: late ones and
// repeats dropped; only numbers that go back far and stay back a new session.
TEST(FrameOrder, LateFramesDropNumbersThatStayBackRestart) {
  using V = kinespec::bridge::FrameOrder::Verdict;
  kinespec::bridge::FrameOrder o(120, 3);
  for (std::uint64_t i = 0; i < 100; ++i) ASSERT_EQ(o.next(i), V::take) << i;
  EXPECT_EQ(o.next(101), V::take);  // (100 lost: a gap)
  EXPECT_EQ(o.next(100), V::drop);  // swapped on the way
  EXPECT_EQ(o.next(101), V::drop);  // twice
  EXPECT_EQ(o.next(102), V::take);
  // back and forth: a frame of 3 s before after every frame: all dropped, the rest taken
  for (std::uint64_t i = 103; i < 1000; ++i) {
    ASSERT_EQ(o.next(i), V::take) << i;
    if (i >= 360) {
      ASSERT_EQ(o.next(i - 360), V::drop) << i;
    }
  }
  // a restart of the measurement: numbers from 0 again, and they stay there
  int restarts = 0, dropped = 0;
  for (std::uint64_t i = 0; i < 20; ++i) {
    const V v = o.next(i);
    restarts += v == V::new_session;
    dropped += v == V::drop;
  }
  EXPECT_EQ(restarts, 1);
  EXPECT_EQ(dropped, int(kinespec::stream::SequenceTracker::kEpochFrames));
  EXPECT_EQ(o.last(), 19u);
  // an absurd number ahead once: dropped, the stream goes on
  EXPECT_EQ(o.next(1u << 30), V::drop);
  EXPECT_EQ(o.next(20), V::take);
}
