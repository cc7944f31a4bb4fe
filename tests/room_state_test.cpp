// room::RoomState, what the dashboard shows, without sockets: the tick's performer entries are
// the one update mapping (room/update_json.hpp) plus the page's own keys, traces are thinned to
// 10 samples a second and kept history_s, label bands merge while a label holds, an ended
// stream stays for history_s and then goes, a new session after the end starts afresh.
#include "room/room_state.hpp"

#include <gtest/gtest.h>

#include <limits>
#include <nlohmann/json.hpp>

#include "kinespec.pb.h"
#include "room/update_json.hpp"

namespace kr = kinespec::room;
namespace wire = kinespec::wire;
using nlohmann::json;

namespace {
wire::FeatureUpdate update(const std::string& id, std::uint64_t seq, const std::string& label) {
  wire::FeatureUpdate u;
  u.set_stream_id(id);
  u.set_sequence(seq);
  u.set_label(label);
  u.set_q1(0.5);
  u.set_qc(-std::numeric_limits<double>::infinity());  // nobody moves: null in JSON
  u.set_window_fill(1.0);
  return u;
}
wire::FeatureUpdate ended(const std::string& id) {
  wire::FeatureUpdate u;
  u.set_stream_id(id);
  u.set_ended(true);
  u.set_end_reason("timeout");
  return u;
}
}  // namespace

TEST(RoomState, TicksHelloBandsAndEndedStreams) {
  kr::RoomState room("tcp://127.0.0.1:1", 60);
  // 2 s at 120 Hz: walk, then 1 s of run
  for (int k = 0; k < 360; ++k)
    room.add(update("anna", std::uint64_t(k), k < 240 ? "walk" : "run"), k / 120.0);
  const json t = json::parse(room.tick(3.0));
  ASSERT_EQ(t["performers"].size(), 1u);
  const json& p = t["performers"][0];
  // the update mapping's keys but distances, and the page's own
  json want = kr::update_json(update("anna", 359, "run"), false);
  EXPECT_FALSE(want.contains("distances"));
  for (const auto& [k, v] : want.items()) EXPECT_TRUE(p.contains(k)) << k;
  EXPECT_EQ(p.size(), want.size() + 2);  // + updates, age_s
  EXPECT_EQ(p["updates"], 360);
  EXPECT_EQ(p["label"], "run");
  EXPECT_TRUE(p["qc"].is_null());
  EXPECT_NEAR(p["age_s"].get<double>(), 3.0 - 359 / 120.0, 1e-12);
  // 10 samples a second: 3 s of updates -> 30 samples (t = 0, 0.1, ... 2.9; one fewer where a
  // difference of 0.1 rounds below it)
  const auto n = t["samples"]["anna"].size();
  EXPECT_TRUE(n == 29 || n == 30) << n;
  EXPECT_TRUE(t["status"].is_null());  // none came
  // samples are sent once
  EXPECT_FALSE(json::parse(room.tick(3.1))["samples"].contains("anna"));
  // the hello has the whole trace and the bands: walk 0..1.99, run 2..2.99
  const json h = json::parse(room.hello(false));
  const json& hp = h["performers"][0];
  EXPECT_EQ(hp["samples"].size(), n);
  ASSERT_EQ(hp["bands"].size(), 2u);
  EXPECT_EQ(hp["bands"][0][2], "walk");
  EXPECT_NEAR(hp["bands"][0][1].get<double>(), 239 / 120.0, 1e-12);
  EXPECT_EQ(hp["bands"][1][2], "run");
  EXPECT_EQ(h["teach"], false);

  // the end: greyed for history_s, then gone; a new session starts afresh
  room.add(ended("anna"), 4.0);
  const json e = json::parse(room.tick(10.0));
  ASSERT_EQ(e["performers"].size(), 1u);
  EXPECT_EQ(e["performers"][0]["ended"], true);
  EXPECT_EQ(e["performers"][0]["end_reason"], "timeout");
  EXPECT_EQ(e["performers"][0]["label"], "run");  // what it last was
  EXPECT_EQ(json::parse(room.tick(64.5))["performers"].size(), 0u);
  room.add(update("anna", 0, "walk"), 65.0);
  room.add(ended("anna"), 66.0);
  room.add(update("anna", 0, "walk"), 67.0);
  EXPECT_EQ(json::parse(room.tick(67.0))["performers"][0]["updates"], 1);
}

TEST(RoomState, StatusOfSeveralNodesIsTheirSum) {
  // Over NATS the statuses of every node arrive: the panel sums them (streams, frames, rates,
  // drops), shows the worst latency, and leaves out a node not heard from for 5 s.
  kr::RoomState room("n", 60);
  auto status = [](const char* node, std::uint64_t frames, unsigned streams, double p99,
                   std::uint64_t late) {
    wire::NodeStatus s;
    s.set_node(node);
    s.set_frames_in(frames);
    s.set_active_streams(streams);
    s.set_latency_p99_us(p99);
    auto* d = s.add_drops();
    d->set_reason("late");
    d->set_count(late);
    return s;
  };
  room.add(status("a", 1000, 10, 300, 1), 1.0);
  room.add(status("b", 5000, 20, 900, 2), 1.2);
  room.add(status("a", 1600, 10, 300, 1), 2.0);  // a: 600 frames/s
  room.add(status("b", 5300, 20, 900, 2), 2.2);  // b: 300 frames/s
  json st = json::parse(room.tick(2.2))["status"];
  EXPECT_EQ(st["nodes"], 2);
  EXPECT_EQ(st["active_streams"], 30u);
  EXPECT_EQ(st["frames_in"], 6900u);
  EXPECT_DOUBLE_EQ(st["frames_per_s"].get<double>(), 900.0);
  EXPECT_DOUBLE_EQ(st["latency_p99_us"].get<double>(), 900.0);
  EXPECT_EQ(st["drops"]["late"], 3u);
  room.add(status("a", 2200, 10, 300, 1), 8.0);  // b silent since 2.2
  st = json::parse(room.tick(8.0))["status"];
  EXPECT_EQ(st["nodes"], 1);
  EXPECT_EQ(st["active_streams"], 10u);
  EXPECT_DOUBLE_EQ(st["frames_per_s"].get<double>(), 100.0);  // (600 frames over 6 s)
}

TEST(RoomState, StatusOfSeveralNodesShowsEachModelAndRecording) {
  // Nodes that run one model show it once; nodes that disagree show each. Their recordings are
  // summed, and one that fails makes the panel's recording fail, with that node's error.
  kr::RoomState room("n", 60);
  auto status = [](const char* node, const char* model, std::uint64_t records, const char* error) {
    wire::NodeStatus s;
    s.set_node(node);
    s.set_model(model);
    auto* r = s.mutable_recording();
    r->set_path(std::string("/rec/") + node + ".kspec");
    r->set_records(records);
    r->set_failing(*error != 0);
    r->set_error(error);
    return s;
  };
  room.add(status("a", "room-1", 100, ""), 1.0);
  room.add(status("b", "room-1", 50, ""), 1.1);
  json st = json::parse(room.tick(1.2))["status"];
  EXPECT_EQ(st["model"], "room-1");
  EXPECT_EQ(st["recording"]["records"], 150u);
  EXPECT_EQ(st["recording"]["path"], "/rec/a.kspec, /rec/b.kspec");
  EXPECT_FALSE(st["recording"]["failing"].get<bool>());
  room.add(status("b", "room-2", 60, "disk full"), 2.0);
  st = json::parse(room.tick(2.0))["status"];
  EXPECT_EQ(st["model"], "room-1 / room-2");
  EXPECT_EQ(st["recording"]["records"], 160u);
  EXPECT_TRUE(st["recording"]["failing"].get<bool>());
  EXPECT_EQ(st["recording"]["error"], "b: disk full");
}

TEST(RoomState, StatusRateFromConsecutiveStatuses) {
  kr::RoomState room("n", 60);
  wire::NodeStatus s;
  s.set_frames_in(1000);
  s.set_model("m:1");
  room.add(s, 1.0);
  s.set_frames_in(1600);
  room.add(s, 2.0);
  const json t = json::parse(room.tick(2.0));
  EXPECT_DOUBLE_EQ(t["status"]["frames_per_s"].get<double>(), 600.0);
  EXPECT_EQ(room.model(), "m:1");
  EXPECT_TRUE(json::parse(room.tick(2.1))["status"].is_null());  // sent once
}
