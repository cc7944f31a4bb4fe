// The node over real loopback sockets: an in-process Node on its own thread, frames sent by a
// real UDP socket, updates read by a real ZeroMQ SUB socket. KINESPEC_CMU_DIR overrides
// ../shared/cmu.
#include "node/node.hpp"

#include <gtest/gtest.h>

#include <filesystem>
#include <sched.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <random>
#include <set>
#include <sstream>
#include <thread>
#include <zmq_addon.hpp>

#include "dsp/motion.hpp"
#include "dsp/pose.hpp"
#include "dsp/sos_filter.hpp"
#include "mocap/feature_input.hpp"
#include "node_helpers.hpp"
#include "stream/recording.hpp"
#include "stream/replay.hpp"
#include "learn/training.hpp"

namespace ks = kinespec::stream;
namespace kl = kinespec::learn;
namespace kn = kinespec::node;
namespace km = kinespec::mocap;
namespace kd = kinespec::dsp;
using namespace std::chrono_literals;
namespace wire = kinespec::wire;
using namespace kinespec::test;

namespace {

// 3 significant digits in scientific notation, for RecordProperty figures.
std::string sci(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%.3g", v);
  return b;
}

/// A node with `threads` shards on ephemeral loopback ports, fed by Node::ingest() (no thread).
kn::Node bare_node(int threads) {
  kn::NodeConfig cfg;
  cfg.threads = threads;
  cfg.udp = {"127.0.0.1:0"};
  cfg.pub = "tcp://127.0.0.1:0";
  return kn::Node(cfg, test_model(cfg.pipeline));
}

/// A node on a thread, a UDP sender and a SUB subscriber, all on 127.0.0.1.
class NodeHarness {
 public:
  explicit NodeHarness(kn::NodeConfig cfg, std::optional<kl::Model> model = {}) {
    cfg.udp = {"127.0.0.1:0"};
    cfg.pub = "tcp://127.0.0.1:0";
    cfg.status_interval_s = 0.05;
    node_ = std::make_unique<kn::Node>(cfg, model ? *model : test_model(cfg.pipeline));
    sink_ = ks::make_udp_sink(node_->udp_endpoints()[0].substr(4));
    sub_.set(zmq::sockopt::subscribe, "");
    sub_.set(zmq::sockopt::rcvhwm, 1000000);
    sub_.connect(node_->pub_endpoint());
    thread_ = std::thread([this] { node_->run(stop_); });
    // wait until the subscription carries messages (a status arrives)
    const auto until = std::chrono::steady_clock::now() + 5s;
    while (std::chrono::steady_clock::now() < until && !last_status_) poll(20ms);
    EXPECT_TRUE(last_status_.has_value()) << "no status from the node";
  }
  ~NodeHarness() { stop(); }

  void stop() {
    if (thread_.joinable()) {
      stop_ = true;
      thread_.join();
      poll(200ms);
    }
  }
  /// One socket's datagrams reach the node in order on loopback, and a stream's messages stay
  /// in order through its shard: a description sent before frames is taken before them.
  void send(const wire::Envelope& e) {
    std::string b;
    e.SerializeToString(&b);
    ASSERT_TRUE(sink_->send(b));
  }
  void send_raw(const std::string& b) { ASSERT_TRUE(sink_->send(b)); }

  /// Reads what arrives for `d`.
  void poll(std::chrono::milliseconds d) {
    const auto until = std::chrono::steady_clock::now() + d;
    zmq::message_t topic, body;
    while (std::chrono::steady_clock::now() < until) {
      zmq::pollitem_t it{sub_.handle(), 0, ZMQ_POLLIN, 0};
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
          until - std::chrono::steady_clock::now());
      zmq::poll(&it, 1, std::clamp(left, 0ms, 10ms));
      while (sub_.recv(topic, zmq::recv_flags::dontwait)) {
        (void)sub_.recv(body);
        const std::string t(static_cast<const char*>(topic.data()), topic.size());
        if (t == "status") {
          wire::NodeStatus s;
          s.ParseFromArray(body.data(), int(body.size()));
          last_status_ = s;
        } else {
          wire::FeatureUpdate u;
          u.ParseFromArray(body.data(), int(body.size()));
          EXPECT_EQ(t, "f/" + u.stream_id());
          updates_.push_back(u);
        }
      }
    }
  }
  /// Polls until `n` updates for `id` arrived or `limit` passed.
  void wait_updates(const std::string& id, std::size_t n,
                    std::chrono::steady_clock::duration limit = 5s) {
    const auto until = std::chrono::steady_clock::now() + limit;
    auto count = [&] {
      return std::size_t(std::count_if(updates_.begin(), updates_.end(), [&](const auto& u) {
        return u.stream_id() == id && !u.ended();
      }));
    };
    while (std::chrono::steady_clock::now() < until && count() < n) poll(20ms);
  }
  std::vector<wire::FeatureUpdate> of(const std::string& id, bool include_ended = false) const {
    std::vector<wire::FeatureUpdate> v;
    for (const auto& u : updates_)
      if (u.stream_id() == id && (include_ended || !u.ended())) v.push_back(u);
    return v;
  }
  /// Waits (up to 5 s) until the node has taken `frames` frames in (counted or dropped): a
  /// sender that waits for it keeps the socket's buffer shallow whatever its size.
  void wait_taken(std::uint64_t frames) {
    const auto until = std::chrono::steady_clock::now() + 5s;
    auto taken = [&] {
      const kn::NodeCounters c = node_->counters();
      std::uint64_t n = c.frames_in;
      for (const auto d : c.drops) n += d;
      return n;
    };
    while (std::chrono::steady_clock::now() < until && taken() < frames)
      std::this_thread::sleep_for(1ms);
  }
  std::uint64_t drops(ks::DropReason r) const { return node_->counters().drops[std::size_t(r)]; }
  const std::optional<wire::NodeStatus>& status() const { return last_status_; }
  kn::Node& node() { return *node_; }

 private:
  zmq::context_t ctx_{1};
  zmq::socket_t sub_{ctx_, zmq::socket_type::sub};
  std::unique_ptr<kn::Node> node_;
  std::unique_ptr<ks::Sink> sink_;
  std::atomic<bool> stop_{false};
  std::thread thread_;
  std::vector<wire::FeatureUpdate> updates_;
  std::optional<wire::NodeStatus> last_status_;
};

/// The offline channels of frames 0..last_frame: the same float frames -> pelvis frame ->
/// causal filter from steady state, one series per channel.
std::vector<std::vector<double>> offline_channels(const SentClip& c, std::size_t last_frame,
                                                  const kl::PipelineSettings& s) {
  std::vector<std::vector<double>> ch(kd::kFeatureChannels);
  std::vector<double> row(kd::kFeatureChannels);
  for (std::size_t f = 0; f <= last_frame; ++f) {
    const auto& p = c.positions[f];
    const auto& q = c.quats[f];
    const Eigen::Matrix3d r =
        Eigen::Quaterniond(q[0], q[1], q[2], q[3]).normalized().toRotationMatrix();
    const std::size_t o = 3 * std::size_t(c.profile.pelvis);
    kd::to_pelvis_frame(std::span<const float>(p), c.profile.major, r,
                        Eigen::Vector3d(p[o], p[o + 1], p[o + 2]), c.info.body_height, row);
    for (std::size_t k = 0; k < row.size(); ++k) ch[k].push_back(row[k]);
  }
  const kd::Sos sos = kd::design({s.filter, s.order, s.cutoff_hz, c.info.rate_hz, s.ripple_db});
  for (auto& x : ch) x = kd::sosfilt_steady(sos, x);
  return ch;
}

/// The offline reference: offline_channels -> speeds -> the last `window` speeds -> features.
kd::Features offline(const SentClip& c, std::size_t last_frame, const kl::PipelineSettings& s,
                     std::size_t window) {
  const auto ch = offline_channels(c, last_frame, s);
  const std::size_t n = last_frame + 1;
  std::vector<double> flat(n * kd::kFeatureChannels);
  for (std::size_t k = 0; k < ch.size(); ++k)
    for (std::size_t f = 0; f < n; ++f) flat[f * kd::kFeatureChannels + k] = ch[k][f];
  const auto v = kd::motion_speed(flat, kd::kFeatureChannels, 1.0 / c.info.rate_hz);
  const std::size_t m = std::min(window, v.size());
  kd::SpectrumAnalyzer an(m, 1.0 / c.info.rate_hz, s.weights);
  return an.features(std::span<const double>(v).subspan(v.size() - m));
}

}  // namespace

// Streaming equals offline: every published q1/qc of a replayed CMU clip equals the offline
// pipeline on the same frames to 1e-9, for a 30 Hz SMPL clip and a 120 Hz ASF/AMC clip, while
// the window fills and after.
TEST(Node, StreamingEqualsOffline) {
  kn::NodeConfig cfg;
  cfg.pipeline.hop_frames = 1;
  cfg.pipeline.window_s = 1.0;
  NodeHarness h(cfg);
  for (const auto& [rel, id] :
       {std::pair{"walk/35_02.bvh", "smpl30"}, std::pair{"walk/35_01.amc", "asf120"}}) {
    const SentClip c = sent_clip(cmu(rel), id, 7);
    h.send(description(c.info));
    for (std::size_t f = 0; f < c.positions.size(); ++f) {
      h.send(frame(c, f, f));
      if (f % 50 == 49) h.wait_taken(f + 1 - 50);  // at most 100 frames in the socket buffer
    }
    const std::size_t expect = c.positions.size() - 3;  // updates once there are >= 3 speeds
    h.wait_updates(id, expect);
    const auto ups = h.of(id);
    ASSERT_EQ(ups.size(), expect) << id;
    const std::size_t window = cfg.pipeline.window_frames(c.info.rate_hz);
    double worst = 0;
    for (const auto& u : ups) {
      const auto ref = offline(c, u.sequence(), cfg.pipeline, window);
      const double e1 = std::abs(u.q1() - ref.q1) / std::max(1.0, std::abs(ref.q1));
      const double ec = std::abs(u.qc() - ref.qc) / std::max(1.0, std::abs(ref.qc));
      worst = std::max({worst, e1, ec});
      ASSERT_LT(e1, 1e-9) << id << " seq " << u.sequence();
      ASSERT_LT(ec, 1e-9) << id << " seq " << u.sequence();
      EXPECT_NEAR(u.window_fill(),
                  double(std::min<std::size_t>(u.sequence(), window)) / double(window), 1e-12);
    }
    RecordProperty(std::string("worst_relative_error_") + id, sci(worst));
  }
  EXPECT_EQ(h.drops(ks::DropReason::late), 0u);
}

// Streams spread over threads: with 1 thread and with 3 (shard 0 on the receiving thread, two
// workers), 12 streams sent interleaved each get every update, in sequence order, equal to the
// offline pipeline, and the counters summed over the shards add up.
class NodeThreads : public ::testing::TestWithParam<std::pair<int, std::size_t>> {};

TEST_P(NodeThreads, EveryStreamInOrderAndEqualToOffline) {
  kn::NodeConfig cfg;
  cfg.threads = GetParam().first;
  cfg.spill_messages = GetParam().second;
  cfg.pipeline.window_s = 1.0;
  NodeHarness h(cfg);
  const SentClip base = sent_clip(cmu("walk/35_02.bvh"), "s", 1);
  std::vector<SentClip> clips;
  for (int i = 0; i < 12; ++i) {
    SentClip c = base;
    c.info.stream_id = std::string("s").append(std::to_string(i));
    c.info.session = std::uint32_t(i + 1);
    h.send(description(c.info));
    clips.push_back(std::move(c));
  }
  constexpr std::size_t kFrames = 60;
  // The first half in one burst, the rest a frame period at a time.
  for (std::size_t f = 0; f < kFrames; ++f) {
    for (std::size_t i = 0; i < clips.size(); ++i)
      h.send(frame(clips[i], (f + 5 * i) % base.positions.size(), f));
    if (f >= kFrames / 2) std::this_thread::sleep_for(2ms);
  }
  const std::size_t window = cfg.pipeline.window_frames(base.info.rate_hz);
  for (std::size_t i = 0; i < clips.size(); ++i) {
    const std::string& id = clips[i].info.stream_id;
    h.wait_updates(id, kFrames - 3);
    const auto ups = h.of(id);
    ASSERT_EQ(ups.size(), kFrames - 3) << id;
    // the reference sees the frames this stream was sent
    SentClip sent = clips[i];
    sent.positions.clear();
    sent.quats.clear();
    for (std::size_t f = 0; f < kFrames; ++f) {
      sent.positions.push_back(clips[i].positions[(f + 5 * i) % base.positions.size()]);
      sent.quats.push_back(clips[i].quats[(f + 5 * i) % base.positions.size()]);
    }
    for (std::size_t k = 0; k < ups.size(); ++k) {
      ASSERT_EQ(ups[k].sequence(), k + 3) << id;
      const auto ref = offline(sent, ups[k].sequence(), cfg.pipeline, window);
      ASSERT_NEAR(ups[k].q1(), ref.q1, 1e-9 * std::max(1.0, std::abs(ref.q1))) << id;
      ASSERT_NEAR(ups[k].qc(), ref.qc, 1e-9 * std::max(1.0, std::abs(ref.qc))) << id;
    }
  }
  h.poll(100ms);
  const kn::NodeCounters c = h.node().counters();
  EXPECT_EQ(c.frames_in, clips.size() * kFrames);
  EXPECT_EQ(c.updates_out, clips.size() * (kFrames - 3));
  ASSERT_TRUE(h.status());
  EXPECT_EQ(h.status()->active_streams(), clips.size());
  h.stop();  // every stream ends, whichever thread ran it
  for (const auto& cl : clips) {
    const auto all = h.of(cl.info.stream_id, true);
    ASSERT_FALSE(all.empty());
    EXPECT_TRUE(all.back().ended()) << cl.info.stream_id;
    EXPECT_EQ(all.back().end_reason(), "shutdown");
  }
}

// (threads, spill_messages): one thread; three, the workers woken for big shares only (here
// mostly the receiving thread runs all); three, the workers woken for every share.
INSTANTIATE_TEST_SUITE_P(Threads, NodeThreads,
                         ::testing::Values(std::pair{1, std::size_t(16)},
                                           std::pair{3, std::size_t(16)},
                                           std::pair{3, std::size_t(1)}));

// Duplicates and late frames are dropped and counted; a short gap is bridged by interpolation;
// a long gap restarts the window.
TEST(Node, SequenceGapsAndReordering) {
  kn::NodeConfig cfg;
  cfg.pipeline.max_bridge_s = 0.1;  // 3 frames at 30 Hz
  NodeHarness h(cfg);
  const SentClip c = sent_clip(cmu("walk/35_02.bvh"), "p", 1);
  h.send(description(c.info));
  for (std::uint64_t s = 0; s < 10; ++s) h.send(frame(c, s, s));
  h.send(frame(c, 9, 9));    // duplicate of the newest
  h.send(frame(c, 5, 5));    // duplicate of an older one
  h.send(frame(c, 12, 12));  // gap of 2: bridged
  h.send(frame(c, 11, 11));  // late
  h.send(frame(c, 13, 13));
  h.wait_updates("p", 9);
  h.poll(100ms);
  EXPECT_EQ(h.drops(ks::DropReason::duplicate), 2u);
  EXPECT_EQ(h.drops(ks::DropReason::late), 1u);
  auto ups = h.of("p");
  ASSERT_EQ(ups.size(), 9u);  // frames 3..9, 12, 13
  EXPECT_EQ(ups.back().frames_bridged(), 2u);
  EXPECT_EQ(ups.back().window_frames(), 13u);  // 14 frames incl. 2 bridged -> 13 speeds
  // a long gap (50 frames > 3): the window restarts
  h.send(frame(c, 63, 63));
  h.send(frame(c, 64, 64));
  h.send(frame(c, 65, 65));
  h.send(frame(c, 66, 66));
  h.wait_updates("p", 10);
  ups = h.of("p");
  ASSERT_EQ(ups.size(), 10u);
  EXPECT_EQ(ups.back().sequence(), 66u);
  EXPECT_EQ(ups.back().window_frames(), 3u);
  EXPECT_EQ(h.node().counters().window_restarts, 1u);
}

// Malformed input of every kind is counted by reason and dropped, while a good stream sent in
// between loses nothing.
TEST(Node, MalformedInputIsCountedAndDropped) {
  kn::NodeConfig cfg;
  NodeHarness h(cfg);
  const SentClip c = sent_clip(cmu("run/09_01.bvh"), "good", 3);
  const SentClip other = sent_clip(cmu("run/09_02.bvh"), "other", 4);
  h.send(frame(other, 0, 0));  // before its description
  h.send(description(c.info));
  std::mt19937 rng(5);
  for (std::size_t f = 0; f < c.positions.size(); ++f) {
    h.send(frame(c, f, f));
    std::string junk(1 + rng() % 300, '\0');
    for (auto& ch : junk) ch = char(rng());
    h.send_raw(junk);  // random bytes: not_protobuf or empty_envelope
    auto bad = frame(c, f, 1000 + f);
    switch (f % 6) {
      case 0:
        bad.mutable_frame()->mutable_positions()->RemoveLast();
        break;
      case 1:
        bad.mutable_frame()->set_positions(3, NAN);
        break;
      case 2:
        bad.mutable_frame()->set_positions(3, 1e9f);
        break;
      case 3:
        bad.mutable_frame()->set_root_orientation(0, 3.0f);
        break;
      case 4:
        bad.mutable_frame()->set_stream_id("bad id!");
        break;
      case 5:
        bad.mutable_frame()->set_session(99);
        break;
    }
    h.send(bad);
  }
  {
    auto three = frame(c, 0, 5000);  // a root orientation of 3 numbers, not a quaternion's 4
    three.mutable_frame()->mutable_root_orientation()->RemoveLast();
    h.send(three);
  }
  h.send_raw(std::string(65400, 'x'));  // over kMaxMessageBytes, under the UDP limit
  auto bad_desc = description(c.info);
  bad_desc.mutable_description()->set_stream_id("d2");
  bad_desc.mutable_description()->set_parent_indices(0, 5);
  h.send(bad_desc);
  h.wait_updates("good", c.positions.size() - 3);
  h.poll(100ms);
  EXPECT_EQ(h.of("good").size(), c.positions.size() - 3);
  const std::size_t n = c.positions.size();
  auto per = [&](std::size_t k) { return (n + 5 - k) / 6; };  // frames f with f % 6 == k
  EXPECT_EQ(h.drops(ks::DropReason::joint_count), per(0));
  EXPECT_EQ(h.drops(ks::DropReason::non_finite), per(1));
  EXPECT_EQ(h.drops(ks::DropReason::absurd_value), per(2) + per(3));
  EXPECT_EQ(h.drops(ks::DropReason::orientation_size), 1u);
  EXPECT_EQ(h.drops(ks::DropReason::bad_stream_id), per(4));
  EXPECT_EQ(h.drops(ks::DropReason::no_description), per(5) + 1);
  EXPECT_EQ(h.drops(ks::DropReason::oversize), 1u);
  EXPECT_EQ(h.drops(ks::DropReason::bad_description), 1u);
  EXPECT_EQ(h.drops(ks::DropReason::not_protobuf) + h.drops(ks::DropReason::empty_envelope), n);
  // and nothing else was dropped, for any other reason
  for (std::size_t r = 0; r < ks::kDropReasons; ++r) {
    const auto reason = ks::DropReason(r);
    switch (reason) {
      case ks::DropReason::joint_count:
      case ks::DropReason::non_finite:
      case ks::DropReason::absurd_value:
      case ks::DropReason::orientation_size:
      case ks::DropReason::bad_stream_id:
      case ks::DropReason::no_description:
      case ks::DropReason::oversize:
      case ks::DropReason::bad_description:
      case ks::DropReason::not_protobuf:
      case ks::DropReason::empty_envelope:
        break;
      default:
        EXPECT_EQ(h.drops(reason), 0u) << ks::to_string(reason);
    }
  }
}

// A sender that restarts (new session, sequence from 0) gets a fresh window, not 'late' drops;
// the old session's stream is ended with reason "restart".
TEST(Node, SenderRestartGetsFreshWindow) {
  kn::NodeConfig cfg;
  NodeHarness h(cfg);
  SentClip c = sent_clip(cmu("walk/35_02.bvh"), "r", 1);
  h.send(description(c.info));
  for (std::uint64_t s = 0; s < 50; ++s) h.send(frame(c, s, s));
  h.wait_updates("r", 47);
  c.info.session = 2;
  h.send(description(c.info));
  for (std::uint64_t s = 0; s < 20; ++s) h.send(frame(c, s, s));
  h.wait_updates("r", 47 + 17);
  EXPECT_EQ(h.drops(ks::DropReason::late), 0u);
  const auto all = h.of("r", true);
  bool restart_seen = false;
  for (const auto& u : all)
    restart_seen |= u.ended() && u.end_reason() == "restart" && u.session() == 1;
  EXPECT_TRUE(restart_seen);
  const auto ups = h.of("r");
  ASSERT_EQ(ups.size(), 47u + 17u);
  EXPECT_EQ(ups.back().session(), 2u);
  EXPECT_EQ(ups.back().window_frames(), 19u);
}

// Senders repeat their description every second; the node recognises an identical repeat by
// its bytes. A repeat must keep the stream and its window as they are (not restart them).
TEST(Node, RepeatedDescriptionKeepsTheWindow) {
  kn::NodeConfig cfg;
  NodeHarness h(cfg);
  const SentClip c = sent_clip(cmu("walk/35_02.bvh"), "rep", 5);
  const auto d = description(c.info);
  h.send(d);
  for (std::uint64_t s = 0; s < 30; ++s) {
    h.send(frame(c, s, s));
    if (s % 10 == 9) h.send(d);
  }
  h.wait_updates("rep", 27);
  const auto ups = h.of("rep", true);
  ASSERT_EQ(ups.size(), 27u);
  EXPECT_EQ(ups.back().window_frames(), 29u);
  for (const auto& u : ups) EXPECT_FALSE(u.ended());
}

// A silent stream is closed after the timeout with an 'ended' update; a cap bounds the number of
// streams and refuses the one over it without disturbing the others.
TEST(Node, TimeoutAndStreamCap) {
  kn::NodeConfig cfg;
  cfg.stream_timeout_s = 0.3;
  cfg.max_streams = 2;
  NodeHarness h(cfg);
  SentClip a = sent_clip(cmu("run/09_01.bvh"), "a", 1);
  SentClip b = a, x = a;
  b.info.stream_id = "b";
  x.info.stream_id = "x";
  h.send(description(a.info));
  h.send(description(b.info));
  h.send(description(x.info));
  for (std::uint64_t s = 0; s < 10; ++s) {
    h.send(frame(a, s, s));
    h.send(frame(b, s, s));
    h.send(frame(x, s, s));
  }
  h.wait_updates("a", 7);
  h.wait_updates("b", 7);
  EXPECT_EQ(h.of("a").size(), 7u);
  EXPECT_EQ(h.of("b").size(), 7u);
  EXPECT_TRUE(h.of("x", true).empty());
  EXPECT_EQ(h.node().counters().streams_refused, 1u);
  EXPECT_EQ(h.drops(ks::DropReason::no_description), 10u);  // x's frames
  h.poll(600ms);                                            // both go silent
  const auto ended = h.of("a", true);
  ASSERT_FALSE(ended.empty());
  EXPECT_TRUE(ended.back().ended());
  EXPECT_EQ(ended.back().end_reason(), "timeout");
  ASSERT_TRUE(h.status());
  EXPECT_EQ(h.status()->active_streams(), 0u);
  EXPECT_EQ(h.status()->streams_closed(), 2u);
  // the cap is free again: x can start now
  h.send(description(x.info));
  for (std::uint64_t s = 0; s < 5; ++s) h.send(frame(x, s, s));
  h.wait_updates("x", 2);
  EXPECT_EQ(h.of("x").size(), 2u);
  // the closed stream's description, byte for byte again, starts it afresh (the node recognises
  // repeats by their bytes: a closed stream's bytes must be forgotten with it)
  h.send(description(a.info));
  for (std::uint64_t s = 0; s < 5; ++s) h.send(frame(a, s, s));
  h.wait_updates("a", 7 + 2);
  const auto again = h.of("a");
  ASSERT_EQ(again.size(), 7u + 2u);
  EXPECT_EQ(again.back().window_frames(), 4u);  // 5 frames, 4 speeds: a fresh window
}

// The node's latency percentiles come from a histogram of whole microseconds: the same values
// as sorting (index floor(p n) of the sorted values), checked on random data of several scales,
// including values past the histogram's range (counted at its end; the maximum stays exact).
TEST(LatencyHistogram, PercentilesEqualSorting) {
  std::mt19937_64 rng(7);
  ks::LatencyHistogram h;
  for (int round = 0; round < 3; ++round) {  // reused after clear()
    std::vector<std::uint64_t> v;
    std::lognormal_distribution<double> d(5.0 + round, 1.5);
    for (int i = 0; i < 20000 + 777 * round; ++i) v.push_back(std::uint64_t(d(rng)));
    v.push_back(5'000'000);  // 5 s: past the range
    for (auto x : v) h.add(x);
    std::vector<std::uint64_t> s = v;
    for (auto& x : s) x = std::min<std::uint64_t>(x, ks::LatencyHistogram::kMaxUs);
    std::sort(s.begin(), s.end());
    ASSERT_EQ(h.count(), v.size());
    EXPECT_EQ(h.max(), 5'000'000u);
    for (double p : {0.0, 0.1, 0.5, 0.9, 0.99, 0.999, 1.0}) {
      const std::size_t k = std::min(s.size() - 1, std::size_t(p * double(s.size())));
      EXPECT_EQ(h.percentile(p), s[k]) << "p " << p << " round " << round;
    }
    h.clear();
    EXPECT_EQ(h.count(), 0u);
    EXPECT_EQ(h.percentile(0.5), 0u);
  }
}

// Labels: 'still' for a window without motion, 'unknown' far from every category, "" until the
// window is min_fill full, else the nearest category; distances to every category are sent.
TEST(Labeller, StillUnknownAndNearest) {
  kl::PipelineSettings s;
  kl::Model m = plane_model(s, {"near", "far"}, {{0, 0}, {100, 100}}, 0.1);
  m.still_speed = 0.05;
  m.unknown_factor = 3;
  kl::Labeller labeller(m, 1.0 / 120);
  std::vector<double> e(kd::kEmbeddingDims, 0.0);
  kl::PipelineOutput o;
  o.update = true;
  o.fill = 1;
  o.mean_speed = 1;
  o.embedding = e;
  auto label = [&](double q1, double qc) {
    o.features = {q1, qc};
    e[0] = q1;
    e[1] = qc;
    return m.class_name(labeller.label(o).smoothed);
  };
  EXPECT_EQ(label(0.1, 0.1), "near");
  const auto& l = labeller.label(o);
  ASSERT_EQ(l.distances.size(), 2u);
  EXPECT_NEAR(l.distances[0], std::sqrt(0.02), 1e-15);
  EXPECT_EQ(m.class_name(l.raw), "near");
  EXPECT_NEAR(l.raw_confidence, 1.0, 1e-12);  // the other centroid is 141 spreads away
  EXPECT_EQ(label(0.4, 0.0), "unknown");      // 0.4 > 3 x 0.1
  o.mean_speed = 0.01;
  EXPECT_EQ(label(0.1, 0.1), "still");
  o.mean_speed = 1;
  EXPECT_EQ(label(-INFINITY, -INFINITY), "still");
  o.fill = 0.4;
  EXPECT_EQ(label(0.1, 0.1), "");
  // 'still' by posture spread (RMS standard deviation of the 48 coordinates) below 0.002
  o.fill = 1;
  o.posture_spread = 0.001;
  m.still_spread = 0.002;
  EXPECT_EQ(label(0.1, 0.1), "still");
  EXPECT_FALSE(kl::is_still(1.0, 0.001, {0.1, 0.1}, 0.05, 0.0009));
  EXPECT_TRUE(kl::is_still(0.01, 0.001, {0.1, 0.1}, 0.05, 0.0009));
  // a model that learned from whole windows (settings.min_fill 1) labels no emptier one (a node
  // uses it only with its own min_fill 1: the setting is bound, settings_test)
  o.posture_spread = 1;
  m.settings.min_fill = 1;
  o.fill = 0.9;
  EXPECT_EQ(label(0.1, 0.1), "");
  o.fill = 1;
  EXPECT_EQ(label(0.1, 0.1), "near");
}

// Through a live node: a performer who stands (the same pose every frame) is labelled still,
// with a distance to every category, and "" while the window is far from half full.
TEST(Node, AStandingPerformerIsStill) {
  kl::PipelineSettings s;
  kl::Model m = plane_model(s, {"near", "far"}, {{0, 0}, {100, 100}}, 0.1);
  m.still_speed = 0.05;
  kn::NodeConfig cfg;
  cfg.pipeline = s;
  NodeHarness h(cfg, m);
  SentClip c = sent_clip(cmu("walk/35_02.bvh"), "statue", 1);
  h.send(description(c.info));
  for (std::uint64_t k = 0; k < 80; ++k) h.send(frame(c, 0, k));  // the same pose every frame
  h.wait_updates("statue", 77);
  const auto ups = h.of("statue");
  ASSERT_EQ(ups.size(), 77u);
  EXPECT_EQ(ups.back().label(), "still");
  EXPECT_EQ(ups.back().distances_size(), 2);
  EXPECT_EQ(ups.front().label(), "");  // window far from half full
}

// A model sent to the node's control socket while two streams (one per shard) go on: their
// updates carry the new model's id and categories from their next frame, with the same
// session, no 'ended', no sequence skipped and the window still full (filters and windows are
// kept); the status names both models; rollback returns to the first; a model of other settings
// and a command that is none are refused with a reason, and the node goes on serving.
TEST(Node, ModelSwitchedWhileTheStreamsGoOn) {
  kl::PipelineSettings s;
  kn::NodeConfig cfg;
  cfg.pipeline = s;
  cfg.threads = 2;
  cfg.control = "tcp://127.0.0.1:0";
  kl::Model first = plane_model(s, {"near", "far"}, {{0, 0}, {100, 100}}, 1000);
  first.id = "first:0";
  NodeHarness h(cfg, first);
  kl::Model second = plane_model(s, {"left", "centre", "right"}, {{0, 0}, {5, 5}, {9, 9}}, 1000);
  // (file names of this test alone: ctest runs the tests of this file in parallel processes,
  // and ModelSwitchesAreRateLimited's second.json, of two categories, once replaced this one)
  const std::string dir = ::testing::TempDir() + "model-switched/";
  std::filesystem::create_directories(dir);
  const std::string second_path = dir + "second.json";
  second.save(second_path);
  kl::PipelineSettings other = s;
  other.window_s = 1.5;
  const std::string other_path = dir + "other.json";
  plane_model(other, {"x", "y"}, {{0, 0}, {1, 1}}, 1).save(other_path);
  const auto text = kl::Model::read_file;

  zmq::context_t ctx(1);
  zmq::socket_t req(ctx, zmq::socket_type::req);
  req.set(zmq::sockopt::linger, 0);
  req.connect(h.node().control_endpoint());
  auto command = [&](std::vector<std::string> parts) {
    std::vector<zmq::const_buffer> b;
    for (const auto& p : parts) b.push_back(zmq::buffer(p));
    (void)zmq::send_multipart(req, b);
    std::vector<zmq::message_t> reply;
    zmq::pollitem_t it{req.handle(), 0, ZMQ_POLLIN, 0};
    EXPECT_EQ(zmq::poll(&it, 1, 5s), 1) << "no answer";
    (void)zmq::recv_multipart(req, std::back_inserter(reply));
    EXPECT_EQ(reply.size(), 2u);
    return std::pair{reply[0].to_string(), reply[1].to_string()};
  };

  std::vector<std::string> ids = {"p0"};  // and one on the other shard
  for (int k = 1; ids.size() < 2; ++k)
    if (kn::shard_of_stream("p" + std::to_string(k), 2) != kn::shard_of_stream("p0", 2))
      ids.push_back("p" + std::to_string(k));
  std::vector<SentClip> clips;
  for (const auto& id : ids) {
    clips.push_back(sent_clip(cmu("walk/35_02.bvh"), id, 1));
    h.send(description(clips.back().info));
  }
  std::uint64_t seq = 0;
  auto send_frames = [&](std::uint64_t n) {
    for (std::uint64_t k = 0; k < n; ++k, ++seq)
      for (auto& c : clips) h.send(frame(c, seq % c.positions.size(), seq));
  };
  send_frames(70);  // 35_02 at 30 Hz, a 2 s window: full after 60
  for (const auto& id : ids) h.wait_updates(id, 67);

  const auto [ok, new_id] = command({"load", second_path, text(second_path)});
  ASSERT_EQ(ok, "ok") << new_id;
  EXPECT_EQ(new_id.rfind("second:", 0), 0u) << new_id;
  EXPECT_EQ(new_id.size(), 7u + 16u);  // "second:" and 8 bytes of hash in hex
  send_frames(30);
  for (const auto& id : ids) h.wait_updates(id, 97);
  for (const auto& id : ids) {
    const auto ups = h.of(id, true);
    ASSERT_EQ(ups.size(), 97u) << id;
    std::size_t switched = ups.size();
    for (std::size_t i = 0; i < ups.size(); ++i) {
      EXPECT_FALSE(ups[i].ended());
      EXPECT_EQ(ups[i].sequence(), i + 3);  // every frame from the third on: none skipped
      EXPECT_EQ(ups[i].session(), 1u);
      if (switched == ups.size() && ups[i].model() == new_id) switched = i;
      EXPECT_EQ(ups[i].model(), switched <= i ? new_id : "first:0") << id << " " << i;
    }
    ASSERT_GE(switched, 67u) << id;                      // not before the command
    EXPECT_LE(switched, 67u + 1) << id;                  // from the next frame on
    EXPECT_DOUBLE_EQ(ups[switched].window_fill(), 1.0);  // the window was kept
    EXPECT_EQ(ups[switched].distances_size(), 3);
    EXPECT_EQ(ups[switched].distances(2).name(), "right");
  }
  h.poll(200ms);
  ASSERT_TRUE(h.status());
  EXPECT_EQ(h.status()->model(), new_id);
  EXPECT_EQ(h.status()->previous_model(), "first:0");

  const auto [refused, why] = command({"load", other_path, text(other_path)});
  EXPECT_EQ(refused, "error");
  EXPECT_NE(why.find("window_s is 2 here but 1.5 in the model"), std::string::npos) << why;
  const auto [bad, what] = command({"unload"});
  EXPECT_EQ(bad, "error");
  EXPECT_NE(what.find("'unload' with 1 parts is no command"), std::string::npos) << what;
  const auto [garbled, reason] = command({"load", "x.json", "{not json"});
  EXPECT_EQ(garbled, "error");
  EXPECT_NE(reason.find("x.json: not valid JSON"), std::string::npos) << reason;
  const auto [back, back_id] = command({"rollback"});
  EXPECT_EQ(back, "ok");
  EXPECT_EQ(back_id, "first:0");
  send_frames(10);
  for (const auto& id : ids) {
    h.wait_updates(id, 107);
    EXPECT_EQ(h.of(id).back().model(), "first:0");
    EXPECT_EQ(h.of(id).back().distances_size(), 2);
  }
}

namespace {
/// A REQ client of the node's control socket: each command answered (status, text).
struct ControlRequests {
  explicit ControlRequests(const std::string& endpoint) {
    req.set(zmq::sockopt::linger, 0);
    req.connect(endpoint);
  }
  std::pair<std::string, std::string> operator()(const std::vector<std::string>& parts) {
    std::vector<zmq::const_buffer> b;
    for (const auto& p : parts) b.push_back(zmq::buffer(p));
    (void)zmq::send_multipart(req, b);
    std::vector<zmq::message_t> reply;
    zmq::pollitem_t it{req.handle(), 0, ZMQ_POLLIN, 0};
    EXPECT_EQ(zmq::poll(&it, 1, 5s), 1) << "no answer";
    (void)zmq::recv_multipart(req, std::back_inserter(reply));
    EXPECT_EQ(reply.size(), 2u);
    return {reply[0].to_string(), reply[1].to_string()};
  }
  zmq::context_t ctx{1};
  zmq::socket_t req{ctx, zmq::socket_type::req};
};
}  // namespace

// A control client that loads and rolls back in a loop had every stream labelled by two models
// in turn (497 switches in 10 s through the dashboard): switches over the control socket are
// taken kModelSwitchBurst at once and kModelSwitchesPerSecond on average; more are refused with
// the time to wait, and one is taken again once that time has passed.
TEST(Node, ModelSwitchesAreRateLimited) {
  kl::PipelineSettings s;
  kn::NodeConfig cfg;
  cfg.pipeline = s;
  cfg.control = "tcp://127.0.0.1:0";
  kl::Model first = plane_model(s, {"near", "far"}, {{0, 0}, {100, 100}}, 1000);
  first.id = "first:0";
  NodeHarness h(cfg, first);
  const std::string dir = ::testing::TempDir() + "model-switches-rate-limited/";  // (its own)
  std::filesystem::create_directories(dir);
  const std::string second = dir + "second.json";
  plane_model(s, {"left", "right"}, {{0, 0}, {9, 9}}, 1000).save(second);
  ControlRequests command(h.node().control_endpoint());
  const auto t0 = std::chrono::steady_clock::now();
  int ok = 0, limited = 0;
  std::string why;
  for (int i = 0; i < 20; ++i) {
    const auto [status, text] = i == 0 ? command({"load", second, kl::Model::read_file(second)})
                                       : command({"rollback"});
    if (status == "ok") ++ok;
    if (text.find("model switches are limited to 4 at once and 1 a second") != std::string::npos) {
      ++limited;
      why = text;
    }
  }
  const double took_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_LE(ok, 4 + int(took_s) + 1);  // the burst and what a second a refill gives
  EXPECT_GE(ok, 4);
  EXPECT_EQ(ok + limited, 20);
  EXPECT_NE(why.find("the next one in"), std::string::npos) << why;
  // the next switch is taken once a second's refill has come, not before
  const auto refused_at = std::chrono::steady_clock::now();
  bool taken = false;
  while (!taken && std::chrono::steady_clock::now() < refused_at + 3s) {
    taken = command({"rollback"}).first == "ok";
    if (!taken) std::this_thread::sleep_for(50ms);  // (asking again is what is paced)
  }
  EXPECT_TRUE(taken);
  EXPECT_GE(std::chrono::steady_clock::now() - refused_at, 300ms);
}

// A stuck subscriber (connected, never reading, tiny buffers) must not slow ingest or the other
// subscribers: ZeroMQ drops its messages past the high-water mark instead of blocking the node.
TEST(Node, StuckSubscriberSlowsNobody) {
  kn::NodeConfig cfg;
  // per subscriber: room for the healthy one to fall behind for a while (1-2 s of these
  // updates: under ASan, beside another test's trainings on 2 cores, its I/O thread was starved
  // past 5000 once), half of what the stuck one is sent
  cfg.pub_hwm = 20000;
  cfg.stream_timeout_s = 30;
  NodeHarness h(cfg);
  zmq::context_t ctx(1);
  zmq::socket_t stuck(ctx, zmq::socket_type::sub);
  stuck.set(zmq::sockopt::rcvhwm, 10);
  stuck.set(zmq::sockopt::rcvbuf, 4096);
  stuck.set(zmq::sockopt::subscribe, "");
  stuck.connect(h.node().pub_endpoint());
  // connected and subscribed: a status arrives (read, then the subscriber stops reading)
  bool heard = false;
  zmq::message_t m;
  for (int i = 0; i < 250 && !heard; ++i) {
    zmq::pollitem_t it{stuck.handle(), 0, ZMQ_POLLIN, 0};
    zmq::poll(&it, 1, 20ms);
    while (stuck.recv(m, zmq::recv_flags::dontwait)) heard = true;
  }
  ASSERT_TRUE(heard)
      << "the stuck subscriber never received anything: the test would prove nothing";
  const SentClip c = sent_clip(cmu("modern/05_04.bvh"), "busy", 9);
  h.send(description(c.info));
  // 40000 updates of ~330 bytes (13 MB): far more than the stuck subscriber's high-water mark
  // and the kernel's socket buffers between the node and it (4 MiB at most) can hold.
  const std::size_t n = 40000;
  for (std::size_t k = 0; k < n; ++k) {
    h.send(frame(c, k % c.positions.size(), k));
    if (k % 25 == 24) h.poll(1ms);  // the healthy subscriber keeps reading
  }
  // (a node built with ASan on the 2-core VM takes 10-20 s for the 40000 frames; a Release one
  // well under 5)
  h.wait_updates("busy", n - 3, 60s);
  EXPECT_EQ(h.of("busy").size(), n - 3);
  EXPECT_EQ(h.node().counters().frames_in, n);
  EXPECT_EQ(h.node().counters().updates_out, n - 3);
  // the stuck one, read now, holds only a fraction of what was published
  std::size_t got = 0;
  while (stuck.recv(m, zmq::recv_flags::dontwait)) ++got;
  EXPECT_LT(got, n);
}

// The node routes messages to threads by the stream id it reads without a full parse: that id
// must be the one protobuf's parser gives, for descriptions, frames, messages concatenated
// (protobuf merges them: the last oneof case and the last stream id win) and garbage (bit flips
// make unknown fields of every wire type, groups included, which the parser skips).
TEST(Wire, PeekStreamIdMatchesTheParser) {
  const SentClip c = sent_clip(cmu("walk/35_02.bvh"), "peek-me", 3);
  std::vector<std::string> cases;
  cases.push_back(description(c.info).SerializeAsString());
  cases.push_back(frame(c, 4, 4).SerializeAsString());
  SentClip other = c;
  other.info.stream_id = "other";
  const std::string d2 = description(other.info).SerializeAsString();
  const std::string f2 = frame(other, 1, 1).SerializeAsString();
  cases.push_back(cases[0] + f2);  // description then another stream's frame: the frame wins
  cases.push_back(f2 + cases[0]);
  cases.push_back(cases[1] + f2);  // two frames merge: the last stream id wins
  {
    wire::Envelope e;
    e.mutable_frame()->set_sequence(9);  // a frame without a stream id after one with
    cases.push_back(cases[1] + e.SerializeAsString());
  }
  cases.push_back(d2 + cases[0]);
  std::mt19937 rng(11);
  for (int i = 0; i < 20000; ++i) {  // truncated and bit-flipped messages
    std::string b = cases[std::size_t(i) % 7];
    if (i % 2) b.resize(rng() % (b.size() + 1));
    for (int k = 0; k < 1 + i % 3; ++k)
      if (!b.empty()) b[rng() % b.size()] ^= char(1u << (rng() % 8));
    cases.push_back(std::move(b));
  }
  int parsed = 0;
  for (const auto& b : cases) {
    const std::string_view peek = ks::peek_stream_id(b);
    wire::Envelope e;
    if (!e.ParseFromString(b)) continue;
    ++parsed;
    const std::string& id = e.has_description() ? e.description().stream_id()
                            : e.has_frame()     ? e.frame().stream_id()
                                                : std::string();
    EXPECT_EQ(peek, id) << "case " << parsed;
  }
  EXPECT_GT(parsed, 1000);
  EXPECT_EQ(ks::peek_stream_id(cases[2]), "other");
  EXPECT_EQ(ks::peek_stream_id(cases[0]), "peek-me");
}

// The UDP receive buffer is the size asked: with SO_RCVBUFFORCE where the process may (root,
// CAP_NET_ADMIN), else capped by net.core.rmem_max.
TEST(Transport, UdpReceiveBufferAsAsked) {
  constexpr int kAsk = 16 << 20;
  const int probe = ::socket(AF_INET, SOCK_DGRAM, 0);
  int v = kAsk;
  const bool can_force = ::setsockopt(probe, SOL_SOCKET, SO_RCVBUFFORCE, &v, sizeof v) == 0;
  ::close(probe);
  long rmem_max = 0;
  std::ifstream("/proc/sys/net/core/rmem_max") >> rmem_max;
  ASSERT_GT(rmem_max, 0);
  ks::UdpReceiver r("127.0.0.1:0", kAsk);
  EXPECT_EQ(r.receive_buffer_bytes(), can_force ? kAsk : int(std::min<long>(kAsk, rmem_max)));
}

// A node that does not read for a while (descheduled, or busy with a burst) loses nothing its
// UDP receive buffer holds: frames sent before it starts reading are all analysed once it does.
// As many as the buffer holds at 2 KiB each (a 500-byte datagram takes ~0.65 KiB of kernel
// memory: a 2 MiB buffer held 3266 of these), at most 16000 (the default 32 MiB holds ~50000,
// ~0.85 s of 500 performers at 120 Hz).
TEST(Node, StallLosesNothingTheBufferHolds) {
  kn::NodeConfig cfg;
  cfg.udp = {"127.0.0.1:0"};
  cfg.pub = "tcp://127.0.0.1:0";
  cfg.stream_timeout_s = 30;
  kn::Node node(cfg, test_model(cfg.pipeline));
  const int granted = ks::UdpReceiver("127.0.0.1:0").receive_buffer_bytes();
  const std::size_t n = std::min<std::size_t>(16000, std::size_t(granted) / 2048);
  ASSERT_GE(n, 1000u);
  auto sink = ks::make_udp_sink(node.udp_endpoints()[0].substr(4));
  const SentClip base = sent_clip(cmu("walk/35_02.bvh"), "stall", 1);
  constexpr std::size_t kStreams = 10;
  std::vector<SentClip> clips(kStreams, base);
  for (std::size_t i = 0; i < kStreams; ++i) {
    clips[i].info.stream_id = std::string("stall").append(std::to_string(i));
    ASSERT_TRUE(sink->send(description(clips[i].info).SerializeAsString()));
  }
  for (std::size_t k = 0; k < n; ++k) {
    const std::size_t i = k % kStreams, f = k / kStreams;
    ASSERT_TRUE(sink->send(frame(clips[i], f % base.positions.size(), f).SerializeAsString()));
  }
  std::atomic<bool> stop{false};
  std::thread t([&] { node.run(stop); });
  const auto until = std::chrono::steady_clock::now() + 20s;
  while (std::chrono::steady_clock::now() < until && node.counters().frames_in < n)
    std::this_thread::sleep_for(20ms);
  stop = true;
  t.join();
  const kn::NodeCounters c = node.counters();
  EXPECT_EQ(c.frames_in, n);
  EXPECT_EQ(c.updates_out, n - 3 * kStreams);
  for (std::size_t r = 0; r < ks::kDropReasons; ++r) EXPECT_EQ(c.drops[r], 0u) << r;
  RecordProperty("frames_held", int(n));
}

// The latency budget (--max-delay-us): frames arriving 1 ms apart at a light load are taken
// in batches (the node wakes once per budget, not per frame, and publishes each batch at
// once), none waits longer than the budget, and each keeps the time it arrived (the kernel's
// stamp), not the time its batch was read: what the updates, the status and a recording say.
TEST(Node, ALightLoadGathersBatchesWithinTheBudget) {
  kn::NodeConfig cfg;
  cfg.max_delay_us = 20000;
  NodeHarness h(cfg);
  const SentClip c = sent_clip(cmu("walk/35_02.bvh"), "gather", 1);
  h.send(description(c.info));
  constexpr std::size_t kFrames = 90;
  for (std::size_t f = 0; f < kFrames; ++f) {
    h.send(frame(c, f, f));
    std::this_thread::sleep_for(1ms);  // the sender's pace, 1000 frames a second
  }
  h.wait_updates("gather", kFrames - 3);
  const auto ups = h.of("gather");
  ASSERT_EQ(ups.size(), kFrames - 3);
  std::set<std::uint64_t> flushes;
  for (std::size_t i = 0; i < ups.size(); ++i) {
    const auto& u = ups[i];
    EXPECT_LE(u.capture_time_ns(), u.receive_time_ns()) << i;
    EXPECT_LE(u.receive_time_ns(), u.publish_time_ns()) << i;
    EXPECT_LT(u.publish_time_ns() - u.receive_time_ns(), 1'000'000'000u) << i;  // (ASan, a VM)
    if (i > 0) {
      EXPECT_GT(u.receive_time_ns(), ups[i - 1].receive_time_ns()) << i;
    }
    flushes.insert(u.publish_time_ns());
  }
  // ~20 frames a batch; one flush a frame without the budget
  EXPECT_LT(flushes.size(), ups.size() / 4);
  RecordProperty("flushes", int(flushes.size()));
}

// One CPU for a light node (colocation.hpp): with nothing or little to take, the node is light,
// and after a second its receiving thread and ZeroMQ's I/O thread share the CPU it is on (read
// back from the kernel, and in its status). A burst over 20000 datagrams a second lets them go
// at once; the end of run() leaves them as they were.
TEST(Node, ALightNodeSharesOneCpuWithZeroMqsIoThread) {
  cpu_set_t all;
  ASSERT_EQ(::sched_getaffinity(0, sizeof all, &all), 0);
  if (CPU_COUNT(&all) < 2) GTEST_SKIP() << "this process may run on one CPU only";
  auto cpus = [](pid_t tid) {
    cpu_set_t s;
    CPU_ZERO(&s);
    return ::sched_getaffinity(tid, sizeof s, &s) == 0 ? CPU_COUNT(&s) : -1;
  };
  for (const bool burst : {true, false}) {
    NodeHarness h{kn::NodeConfig{}};
    const auto io = kn::ThreadColocation(h.node().zmq_thread_name_prefix()).io_threads();
    ASSERT_EQ(io.size(), 1u);
    const auto until = std::chrono::steady_clock::now() + 10s;
    while (std::chrono::steady_clock::now() < until && cpus(io[0]) != 1) h.poll(10ms);
    ASSERT_EQ(cpus(io[0]), 1) << "not pinned in 10 s";
    // the status says which CPU
    while (std::chrono::steady_clock::now() < until && !h.status()->has_colocated_cpu())
      h.poll(10ms);
    ASSERT_TRUE(h.status()->has_colocated_cpu());
    cpu_set_t on;
    ASSERT_EQ(::sched_getaffinity(io[0], sizeof on, &on), 0);
    EXPECT_TRUE(CPU_ISSET(int(h.status()->colocated_cpu()), &on));
    if (burst) {
      // malformed datagrams, counted and dropped: 200 a millisecond is 10 times the limit
      while (std::chrono::steady_clock::now() < until && cpus(io[0]) == 1) {
        for (int i = 0; i < 200; ++i) h.send_raw("not an envelope");
        std::this_thread::sleep_for(1ms);
      }
      EXPECT_EQ(cpus(io[0]), CPU_COUNT(&all)) << "still pinned under a burst";
      h.poll(200ms);  // (a status or more after it)
      EXPECT_FALSE(h.status()->has_colocated_cpu());
      std::uint64_t dropped = 0;
      for (const auto d : h.node().counters().drops) dropped += d;
      EXPECT_GT(dropped, 200u);
    } else {
      h.stop();
      EXPECT_EQ(cpus(io[0]), CPU_COUNT(&all)) << "still pinned after run()";
    }
  }
}

// --publish-hz: a stream's update goes out once a period (rate / publish_hz frames, on average)
// and whenever its label changes; what goes out is the update an unthinned node publishes for
// that frame (the newest values). Worked here by hand from the unthinned node's updates.
TEST(Node, APublishRateSendsEachStreamsNewestUpdateOncePerPeriod) {
  const SentClip c = sent_clip(cmu("walk/35_02.bvh"), "thin", 1);  // 30 Hz, 102 frames
  const auto stream_all = [&](NodeHarness& h, std::size_t updates) {
    h.send(description(c.info));
    for (std::size_t f = 0; f < c.positions.size(); ++f) {
      h.send(frame(c, f, f));
      if (f % 20 == 19) h.wait_taken(f + 1);  // (the socket's buffer stays shallow)
    }
    h.wait_updates("thin", updates);
    return h.of("thin");
  };
  kn::NodeConfig cfg;
  NodeHarness every(cfg);
  const auto all = stream_all(every, c.positions.size() - 3);
  ASSERT_EQ(all.size(), c.positions.size() - 3);
  // the rule: 30 Hz / 7 Hz = a period of 4.29 frames
  const double period = c.info.rate_hz / 7.0;
  std::vector<const wire::FeatureUpdate*> want;
  double due = 0;
  std::string last_label = "(none)";
  for (const auto& u : all) {
    const double at = double(u.sequence());
    if (at + 1e-9 >= due) {
      due = at - due >= period ? at + period : due + period;
    } else if (u.label() == last_label) {
      continue;
    }
    last_label = u.label();
    want.push_back(&u);
  }
  cfg.publish_hz = 7;
  NodeHarness thinned(cfg);
  const auto got = stream_all(thinned, want.size());
  ASSERT_EQ(got.size(), want.size());
  for (std::size_t i = 0; i < got.size(); ++i) {
    EXPECT_EQ(got[i].sequence(), want[i]->sequence()) << i;
    EXPECT_EQ(got[i].q1(), want[i]->q1()) << i;
    EXPECT_EQ(got[i].label(), want[i]->label()) << i;
  }
  // ~7 a second over 3.3 s, and every label change of the stream among them
  EXPECT_GE(got.size(), 22u);
  EXPECT_LT(got.size(), all.size() / 3);
  RecordProperty("published", int(got.size()));
}

// The wire budget of issue 3: a frame of a 31-joint skeleton (cgspeed MotionBuilder, 38 joints
// with its End Sites, and a root orientation) fits in one 1400-byte datagram.
TEST(Wire, FrameOf31JointsFitsOneDatagram) {
  const SentClip c = sent_clip(cmu("modern/05_04.bvh"), "a_long_performer_name_01", 0xffffffffu);
  EXPECT_EQ(c.info.joint_names.size(), 38u);
  wire::Envelope e = frame(c, 100, 1ull << 40);
  EXPECT_LT(e.ByteSizeLong(), 1400u);
}

TEST(Node, RefusesAModelTrainedWithOtherSettings) {
  kn::NodeConfig cfg;
  kl::Model m = test_model(cfg.pipeline);
  m.settings.cutoff_hz = 4;
  m.settings.weights.k2 = 3;
  cfg.udp = {"127.0.0.1:0"};
  cfg.pub = "tcp://127.0.0.1:0";
  try {
    kn::Node n(cfg, m);
    FAIL() << "accepted";
  } catch (const std::runtime_error& e) {
    const std::string w = e.what();
    EXPECT_NE(w.find("cutoff_hz is 6 here but 4 in the model"), std::string::npos) << w;
    EXPECT_NE(w.find("k2 is 1 here but 3 in the model"), std::string::npos) << w;
  }
}

// Streaming equals offline for the labels: every update of a clip streamed into a live node
// with the shipped model carries the label, raw label, confidence and runner-up that
// `kinespec train` / `evaluate` compute for the same frames without sockets (stream_clip +
// Labeller), and a clip of a category's motion is mostly labelled with it.
TEST(Node, LabelsStreamingEqualOffline) {
  const auto model = kl::Model::load(KINESPEC_DEFAULT_MODEL);
  kn::NodeConfig cfg;
  cfg.pipeline = model.settings;
  NodeHarness h(cfg, model);
  const std::string rel = "punch/144_13.bvh";
  const SentClip c = sent_clip(cmu(rel), "boxer", 3);
  h.send(description(c.info));
  for (std::size_t f = 0; f < c.positions.size(); ++f) {
    h.send(frame(c, f, f));
    if (f % 50 == 49) h.wait_taken(f + 1 - 50);  // at most 100 frames in the socket buffer
  }
  const std::size_t expect = c.positions.size() - 3;
  h.wait_updates("boxer", expect);
  const auto ups = h.of("boxer");
  ASSERT_EQ(ups.size(), expect);

  kl::AnalyzerCache cache(model.settings.weights);
  const auto windows = kl::stream_clip(km::load_clip(cmu(rel)), model.settings, cache);
  ASSERT_EQ(windows.size(), ups.size());
  kl::Labeller labeller(model, double(model.settings.hop_frames) / c.info.rate_hz);
  std::size_t labelled = 0, right = 0;
  for (std::size_t i = 0; i < ups.size(); ++i) {
    const auto& l = labeller.label(windows[i].output());
    const auto& u = ups[i];
    ASSERT_EQ(u.label(), model.class_name(l.smoothed)) << "update " << i;
    ASSERT_EQ(u.raw_label(), model.class_name(l.raw)) << "update " << i;
    ASSERT_EQ(u.runner_up(), model.class_name(l.runner_up)) << "update " << i;
    ASSERT_NEAR(u.confidence(), l.confidence, 1e-12) << "update " << i;
    ASSERT_EQ(u.distances_size(), int(model.categories()));
    for (int k = 0; k < u.distances_size(); ++k)
      ASSERT_NEAR(u.distances(k).distance(), l.distances[std::size_t(k)], 1e-9);
    if (!u.label().empty()) {
      ++labelled;
      right += u.label() == "punch";
      EXPECT_GE(u.confidence(), 0.0);
      EXPECT_LE(u.confidence(), 1.0);
    }
  }
  EXPECT_GT(labelled, ups.size() / 2);
  // a training clip of the shipped model (89% of its windows when the model was made)
  EXPECT_GT(double(right) / double(labelled), 0.8);
}

namespace {
/// The reference of the parts that are functions of others (dsp/embedding.hpp's definitions):
/// travel_dir and travel_pace from travel; twist from segment_dirs; speed_shape, accel_shape from
/// ln RMS speed and the mean squared accelerations `accel_ms`; swing_shape from the segment
/// directions' standard deviations `swing`.
void reference_shapes(std::vector<double>& ref, const std::vector<double>& accel_ms,
                      const std::vector<double>& swing) {
  using P = kd::EmbeddingPart;
  const std::size_t tr = kd::part_range(P::travel).offset;
  const double norm = std::hypot(ref[tr], ref[tr + 1], ref[tr + 2]);
  for (std::size_t a = 0; a < 3; ++a)
    ref[kd::part_range(P::travel_dir).offset + a] = ref[tr + a] / std::max(norm, 0.05);
  ref[kd::part_range(P::travel_pace).offset] = std::log(std::max(norm, 0.05));
  for (std::size_t a = 0; a < 3; ++a)  // the shoulder girdle: segment 12 of 13
    ref[kd::part_range(P::twist).offset + a] = ref[kd::part_range(P::segment_dirs).offset + 36 + a];
  double speed_mean = 0, accel_mean = 0;
  for (std::size_t j = 0; j < kd::kMajorJoints; ++j) {
    speed_mean += ref[kd::part_range(P::joint_speed).offset + j] / double(kd::kMajorJoints);
    accel_mean += 0.5 * std::log(std::max(accel_ms[j], 1e-12)) / double(kd::kMajorJoints);
  }
  for (std::size_t j = 0; j < kd::kMajorJoints; ++j) {
    ref[kd::part_range(P::speed_shape).offset + j] =
        ref[kd::part_range(P::joint_speed).offset + j] - speed_mean;
    ref[kd::part_range(P::accel_shape).offset + j] =
        0.5 * std::log(std::max(accel_ms[j], 1e-12)) - accel_mean;
  }
  double ss = 0;
  for (const double w : swing) ss += w * w;
  for (std::size_t i = 0; i < swing.size(); ++i)
    ref[kd::part_range(P::swing_shape).offset + i] = swing[i] / std::sqrt(ss);
}
}  // namespace

// The pipeline's label embedding equals an independent two-pass computation over the offline
// channels (same float frames, sosfilt from steady state): the mean and standard deviation of
// each coordinate and ln RMS speed of each joint over the frames the posture window covers (the
// latest whole eighths of the window, docs/labels.md), the segments' directions, the pelvis velocity,
// the joints' accelerations, the trunk's tilt and the shape parts made of them, to 1e-9, filling
// and after.
TEST(PerformerPipeline, EmbeddingEqualsTwoPassOffline) {
  const SentClip c = sent_clip(cmu("walk/35_02.bvh"), "w", 1);
  kl::PipelineSettings s;
  s.window_s = 1.0;
  kl::AnalyzerCache cache(s.weights);
  kl::PerformerPipeline pipe(s, c.info.rate_hz, c.info.body_height, c.profile);
  const auto analyzer = cache.get(pipe.window_length(), pipe.dt_s());
  const std::size_t n = c.positions.size(), nc = kd::kFeatureChannels;
  const auto ch = offline_channels(c, n - 1, s);
  const std::size_t window = s.window_frames(c.info.rate_hz);
  double worst = 0;
  std::size_t checked = 0;
  for (std::size_t f = 0; f < n; ++f) {
    const auto out = pipe.push(c.positions[f], c.quats[f].data(), 0, *analyzer);
    if (!out.update) continue;
    // f speed samples so far (one per frame pair); blocks of B = window / 8 (rounded up): the
    // partial block and the complete ones that fit in the window -> frames f-m+1..f
    const std::size_t b = (window + 7) / 8, partial = f % b;
    const std::size_t m = partial + std::min(f / b, (window - partial) / b) * b;
    std::vector<double> ref(kd::kEmbeddingDims, 0.0);
    for (std::size_t k = 0; k < nc; ++k) {
      double mean = 0, var = 0;
      for (std::size_t t = f + 1 - m; t <= f; ++t) mean += ch[k][t];
      mean /= double(m);
      for (std::size_t t = f + 1 - m; t <= f; ++t) var += (ch[k][t] - mean) * (ch[k][t] - mean);
      ref[2 + k] = mean;
      ref[2 + nc + k] = std::sqrt(var / double(m));
    }
    const double rate = c.info.rate_hz;
    for (std::size_t j = 0; j < kd::kMajorJoints; ++j) {
      double ms = 0;
      for (std::size_t t = f + 1 - m; t <= f; ++t)
        for (std::size_t a = 0; a < 3; ++a) {
          const double d = (ch[3 * j + a][t] - ch[3 * j + a][t - 1]) * rate;
          ms += d * d;
        }
      ref[2 + 2 * nc + j] = 0.5 * std::log(ms / double(m));
    }
    // the joints' mean squared acceleration: second differences, 0 at the stream's first step
    std::vector<double> accel_ms(kd::kMajorJoints, 0.0);
    for (std::size_t j = 0; j < kd::kMajorJoints; ++j)
      for (std::size_t t = f + 1 - m; t <= f; ++t)
        for (std::size_t a = 0; t >= 2 && a < 3; ++a) {
          const auto& x = ch[3 * j + a];
          const double dd = (x[t] - 2 * x[t - 1] + x[t - 2]) * rate * rate;
          accel_ms[j] += dd * dd / double(m);
        }
    // the segments' mean unit directions (pelvis -> knee, neck -> head, ...)
    const std::size_t so = kd::part_range(kd::EmbeddingPart::segment_dirs).offset;
    std::vector<double> swing(3 * kd::kSegments, 0.0);  // their mean square, then deviation
    for (std::size_t g = 0; g < kd::kSegments; ++g) {
      const auto [from, to] = kd::kSegmentJoints[g];
      for (std::size_t t = f + 1 - m; t <= f; ++t) {
        double d[3], n2 = 0;
        for (std::size_t a = 0; a < 3; ++a) {
          d[a] =
              ch[3 * std::size_t(to) + a][t] - (from < 0 ? 0.0 : ch[3 * std::size_t(from) + a][t]);
          n2 += d[a] * d[a];
        }
        for (std::size_t a = 0; a < 3; ++a) {
          ref[so + 3 * g + a] += d[a] / std::sqrt(n2) / double(m);
          swing[3 * g + a] += d[a] * d[a] / n2 / double(m);
        }
      }
    }
    for (std::size_t i = 0; i < swing.size(); ++i)
      swing[i] = std::sqrt(std::max(0.0, swing[i] - ref[so + i] * ref[so + i]));
    // tilt_swing: the deviation of the trunk's (pelvis -> neck) unit direction along world Y,
    // the frame's rotation applied to the direction in the pelvis frame
    double tilt = 0, tilt2 = 0;
    for (std::size_t t = f + 1 - m; t <= f; ++t) {
      const auto& q = c.quats[t];
      const Eigen::Matrix3d r =
          Eigen::Quaterniond(q[0], q[1], q[2], q[3]).normalized().toRotationMatrix();
      Eigen::Vector3d neck;
      const auto neck_joint = std::size_t(kd::kSegmentJoints[kd::kTrunkSegment].to);
      for (Eigen::Index a = 0; a < 3; ++a) neck[a] = ch[3 * neck_joint + std::size_t(a)][t];
      const double up = (r * neck.normalized())[1];
      tilt += up / double(m);
      tilt2 += up * up / double(m);
    }
    ref[kd::part_range(kd::EmbeddingPart::tilt_swing).offset] =
        std::sqrt(std::max(0.0, tilt2 - tilt * tilt));
    // travel: the pelvis's displacement per frame in that frame's pelvis axes, mean over them
    const std::size_t to = kd::part_range(kd::EmbeddingPart::travel).offset;
    const std::size_t ts = kd::part_range(kd::EmbeddingPart::travel_spread).offset;
    const std::size_t pv = 3 * std::size_t(c.profile.pelvis);
    for (std::size_t t = f + 1 - m; t <= f; ++t) {
      const auto& q = c.quats[t];
      const Eigen::Matrix3d r =
          Eigen::Quaterniond(q[0], q[1], q[2], q[3]).normalized().toRotationMatrix();
      Eigen::Vector3d d;
      for (Eigen::Index a = 0; a < 3; ++a)
        d[a] = double(c.positions[t][pv + std::size_t(a)]) -
               double(c.positions[t - 1][pv + std::size_t(a)]);
      const Eigen::Vector3d v = r.transpose() * d * rate / c.info.body_height;
      for (std::size_t a = 0; a < 3; ++a) {
        ref[to + a] += v[Eigen::Index(a)] / double(m);
        ref[ts + a] += v[Eigen::Index(a)] * v[Eigen::Index(a)] / double(m);
      }
    }
    for (std::size_t a = 0; a < 3; ++a)
      ref[ts + a] = std::sqrt(std::max(0.0, ref[ts + a] - ref[to + a] * ref[to + a]));
    reference_shapes(ref, accel_ms, swing);
    for (std::size_t d = 2; d < kd::kEmbeddingDims; ++d) {
      const double e = std::abs(out.embedding[d] - ref[d]) / std::max(1.0, std::abs(ref[d]));
      worst = std::max(worst, e);
      ASSERT_LT(e, 1e-9) << "frame " << f << " dim " << d;
      ++checked;
    }
    double var = 0;
    for (std::size_t k = 0; k < nc; ++k) var += ref[2 + nc + k] * ref[2 + nc + k];
    EXPECT_NEAR(out.posture_spread, std::sqrt(var / double(nc)), 1e-12);
    EXPECT_EQ(out.embedding[0], out.features.q1);
    EXPECT_EQ(out.embedding[1], out.features.qc);
  }
  EXPECT_GT(checked, 90u * 231u);
  RecordProperty("worst_relative_error", sci(worst));
}

// A stream's up axis: a bow of bandai-1 turned from Y up to Z up ((x, y, z) -> (x, -z, y), exact
// in float) and described so gives the same embedding to 1e-8, tilt_swing included (the pelvis
// frame from the points, as for a stream without orientations), filling and after; read as Y up,
// its tilt_swing is another.
TEST(PerformerPipeline, TheTrunksTiltIsMeasuredAlongTheStreamsUpAxis) {
  const SentClip c = sent_clip(bandai("dataset-1_bow_normal_001.bvh"), "b", 1);
  kl::PipelineSettings s;
  kl::AnalyzerCache cache(s.weights);
  kl::PerformerPipeline y_up(s, c.info.rate_hz, c.info.body_height, c.profile, {}, 1);
  kl::PerformerPipeline z_up(s, c.info.rate_hz, c.info.body_height, c.profile, {}, 2);
  kl::PerformerPipeline misread(s, c.info.rate_hz, c.info.body_height, c.profile, {}, 1);
  const auto analyzer = cache.get(y_up.window_length(), y_up.dt_s());
  const std::size_t tilt = kd::part_range(kd::EmbeddingPart::tilt_swing).offset;
  double worst = 0, apart = 0, level = 0;
  std::size_t compared = 0;
  for (const auto& p : c.positions) {
    std::vector<float> turned(p.size());
    for (std::size_t j = 0; j + 2 < p.size(); j += 3) {
      turned[j] = p[j];
      turned[j + 1] = -p[j + 2];
      turned[j + 2] = p[j + 1];
    }
    const auto a = y_up.push(p, nullptr, 0, *analyzer);
    const auto b = z_up.push(turned, nullptr, 0, *analyzer);
    const auto wrong = misread.push(turned, nullptr, 0, *analyzer);
    ASSERT_EQ(a.update, b.update);
    if (!a.update) continue;
    for (std::size_t d = 0; d < kd::kEmbeddingDims; ++d)
      worst = std::max(worst, std::abs(a.embedding[d] - b.embedding[d]) /
                                  std::max(1.0, std::abs(a.embedding[d])));
    apart = std::max(apart, std::abs(wrong.embedding[tilt] - a.embedding[tilt]));
    level = std::max(level, a.embedding[tilt]);
    ++compared;
  }
  ASSERT_GT(compared, 100u);
  EXPECT_LT(worst, 1e-8);  // rounding: the frame is built from turned points
  EXPECT_GT(level, 0.05);  // a bow bends the trunk: its tilt swings
  EXPECT_GT(apart, 0.02);  // what reading the wrong axis would give
  RecordProperty("worst_relative_error", sci(worst));
}

// A looping clip starts each pass as a new session, described before its first frame: the node
// starts the window again at the clip's start instead of analysing the jump from its last frame
// to its first (a bow of bandai-1 looped was labelled walk for 1.5 s after each seam).
TEST(Replay, ALoopedClipIsANewSessionEachPass) {
  const auto track = ks::make_clip_track(km::load_clip(cmu("walk/35_02.bvh")), "w", true);
  const std::uint64_t n = track->frames_total();
  std::string out;
  wire::Envelope e;
  std::optional<std::uint32_t> first, described;
  std::uint64_t frames = 0, last_offset = 0;
  while (frames < 2 * n + 10) {
    const auto offset = track->next_offset_ns();
    ASSERT_TRUE(offset);
    ASSERT_GE(*offset, last_offset);  // in schedule order
    last_offset = *offset;
    const bool is_frame = track->next(out, 0);
    ASSERT_TRUE(e.ParseFromString(out));
    if (!is_frame) {
      ASSERT_TRUE(e.has_description());
      described = e.description().session();
      continue;
    }
    const auto& f = e.frame();
    if (!first) first = f.session();
    EXPECT_EQ(f.sequence(), frames);  // sequence numbers keep counting
    ASSERT_EQ(f.session(), *first + std::uint32_t(frames / n)) << "frame " << frames;
    ASSERT_EQ(described, f.session()) << "frame " << frames << ": its session undescribed";
    ++frames;
  }
}

// A .kspec whose receive times lie years apart (a damaged record) made the replay schedule's
// start + offset overflow (undefined behaviour); it is refused, naming the record.
TEST(Replay, ARecordYearsFromTheOthersIsRefused) {
  const std::string path = ::testing::TempDir() + "gap.kspec";
  {
    ks::RecordingWriter w(path);
    wire::Envelope e;
    ks::FrameData d;
    d.stream_id = "s";
    d.positions = {0, 0, 0};
    ks::to_wire(d, e.mutable_frame());
    const std::string bytes = e.SerializeAsString();
    w.add(1'000'000'000ull, bytes);
    w.add(1'000'000'000ull + 8'333'333ull, bytes);
    w.add(1ull << 63, bytes);
    w.flush();
  }
  try {
    (void)ks::make_recording_track(path, ks::index_recording(path), false);
    ADD_FAILURE() << "no error";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("record 3 was received"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("more than a week"), std::string::npos) << e.what();
  }
}

// Routing reads the stream id without a full parse (peek_stream_id) and gives up on unknown
// groups nested deeper than 32 levels, which protobuf parses: such a frame was routed as if it
// had no id and analysed in another shard than its stream's (two streams with one id were
// published). Now a message whose parsed id differs from the routed one is refused.
TEST(Node, MessagesRoutingCannotReadAreRefused) {
  kn::Node node = bare_node(2);
  const SentClip c = sent_clip(cmu("walk/35_02.bvh"), "victim", 1);
  node.ingest(description(c.info).SerializeAsString(), ks::now_ns());
  const std::string good = frame(c, 0, 0).SerializeAsString();
  node.ingest(good, ks::now_ns());
  // the same frame with 40 nested unknown groups (field 15) before its fields
  const wire::Envelope e = frame(c, 1, 1);
  std::string inner;
  for (int k = 0; k < 40; ++k) inner.push_back(char((15 << 3) | 3));
  for (int k = 0; k < 40; ++k) inner.push_back(char((15 << 3) | 4));
  inner += e.frame().SerializeAsString();
  std::string forged;
  forged.push_back(char((2 << 3) | 2));
  ks::append_varint(forged, inner.size());
  forged += inner;
  wire::Envelope check;
  ASSERT_TRUE(check.ParseFromString(forged));  // protobuf reads it, with the real id
  ASSERT_EQ(check.frame().stream_id(), "victim");
  EXPECT_EQ(ks::peek_stream_id(forged), "");  // routing cannot
  node.ingest(forged, ks::now_ns());
  const auto n = node.counters();
  EXPECT_EQ(n.drops[std::size_t(ks::DropReason::unroutable)], 1u);
  EXPECT_EQ(n.frames_in, 1u);  // only the plain frame
}

namespace {
double rss_mb() {
  std::ifstream in("/proc/self/statm");
  double pages_total = 0, pages_rss = 0;
  in >> pages_total >> pages_rss;
  return pages_rss * double(::sysconf(_SC_PAGESIZE)) / (1 << 20);
}
}  // namespace

// A sender announcing a new rate for its stream again and again grew each thread's analyzer
// cache (one FFT set per (window, rate), never freed): 300 rates took 220 MB that stayed after
// the stream closed. The cache is bounded; a stream's analyzer lives as long as the stream.
TEST(Node, AnalyzerMemoryIsBoundedWhateverTheRates) {
  kl::AnalyzerCache cache(kd::FeatureWeights{1, 1}, 4);
  const auto kept = cache.get(240, 1.0 / 120);
  for (int r = 0; r < 20; ++r) (void)cache.get(240, 1.0 / (30 + r));
  EXPECT_EQ(cache.size(), 4u);
  std::vector<double> v(240, 1.0);
  for (std::size_t i = 0; i < v.size(); ++i) v[i] = std::sin(0.3 * double(i));
  EXPECT_TRUE(std::isfinite(kept->features(v).q1));  // evicted from the cache, still alive

  kn::Node node = bare_node(1);
  SentClip c = sent_clip(cmu("walk/35_02.bvh"), "shifty", 1);
  const double before = rss_mb();
  for (int k = 0; k < 300; ++k) {
    c.info.rate_hz = 30.0 + k;  // each a new session: a restart of the stream at another rate
    c.info.session = std::uint32_t(k + 1);
    node.ingest(description(c.info).SerializeAsString(), ks::now_ns());
    for (std::uint64_t f = 0; f < 4; ++f)
      node.ingest(frame(c, f, f).SerializeAsString(), ks::now_ns());
  }
  const double grown = rss_mb() - before;
  RecordProperty("rss_growth_mb", sci(grown));
  EXPECT_LT(grown, 6.0);  // measured: 0.7 MB bounded, 18.6 MB with an unbounded cache
  EXPECT_EQ(node.counters().streams_closed, 299u);  // every new rate restarted the stream
}

// One forged frame with sequence 2^63 was adopted as the stream's newest, and every later
// honest frame was then 'late': the stream froze until its sender restarted. A jump further
// than the stream can have been silent is dropped and never adopted.
TEST(Node, AnAbsurdSequenceJumpIsNotAdopted) {
  kn::Node node = bare_node(1);
  const SentClip c = sent_clip(cmu("walk/35_02.bvh"), "victim", 1);
  node.ingest(description(c.info).SerializeAsString(), ks::now_ns());
  for (std::uint64_t f = 0; f < 10; ++f)
    node.ingest(frame(c, f, f).SerializeAsString(), ks::now_ns());
  node.ingest(frame(c, 10, std::uint64_t(1) << 63).SerializeAsString(), ks::now_ns());
  // 200 frames later (6.7 s at 30 Hz: longer than the 5 s timeout allows) is absurd as well
  node.ingest(frame(c, 10, 9 + 200).SerializeAsString(), ks::now_ns());
  for (std::uint64_t f = 10; f < 20; ++f)
    node.ingest(frame(c, f, f).SerializeAsString(), ks::now_ns());
  const auto n = node.counters();
  EXPECT_EQ(n.drops[std::size_t(ks::DropReason::sequence_jump)], 2u);
  EXPECT_EQ(n.drops[std::size_t(ks::DropReason::late)], 0u);
  EXPECT_EQ(n.frames_in, 20u);  // the honest frames all analysed
  // a real gap of 3 s (90 frames) within the timeout is taken (the window restarts)
  node.ingest(frame(c, 20, 19 + 90).SerializeAsString(), ks::now_ns());
  EXPECT_EQ(node.counters().frames_in, 21u);
}

// Anyone who reached the UDP port could take over a performer: a forged description with the
// victim's id and a new session restarted the stream (10 forged in 2 s: 6 restarts). A stream
// is now bound to the sender of its description: other senders are refused while it is alive,
// and a sender that really restarts on a new port is taken back once its old port is quiet.
TEST(Node, AStreamIsBoundToItsSender) {
  kn::NodeConfig cfg;
  cfg.pipeline.window_s = 1.0;
  NodeHarness h(cfg);
  const std::string where = h.node().udp_endpoints()[0].substr(4);
  auto forger = ks::make_udp_sink(where);
  SentClip c = sent_clip(cmu("walk/35_02.bvh"), "victim", 1);
  h.send(description(c.info));
  SentClip forged = c;
  forged.info.session = 666;
  for (std::uint64_t f = 0; f < 60; ++f) {
    h.send(frame(c, f, f));
    if (f % 6 == 0) {  // forged descriptions, and frames with the victim's session
      std::string b;
      description(forged.info).SerializeToString(&b);
      ASSERT_TRUE(forger->send(b));
      frame(c, f, f + 1000).SerializeToString(&b);
      ASSERT_TRUE(forger->send(b));
    }
    std::this_thread::sleep_for(1ms);
  }
  h.wait_updates("victim", 57);
  EXPECT_EQ(h.of("victim").size(), 57u);  // every honest frame analysed, in one session
  EXPECT_EQ(h.drops(ks::DropReason::foreign_source), 20u);
  EXPECT_EQ(h.node().counters().streams_closed, 0u);
  for (const auto& u : h.of("victim")) EXPECT_EQ(u.session(), 1u);

  // The real sender restarts on another port after 1.2 s of silence: taken back.
  std::this_thread::sleep_for(1200ms);  // (the rule tested: the old port quiet for 1 s)
  auto restarted = ks::make_udp_sink(where);
  SentClip again = c;
  again.info.session = 2;
  std::string b;
  description(again.info).SerializeToString(&b);
  ASSERT_TRUE(restarted->send(b));
  for (std::uint64_t f = 0; f < 10; ++f) {
    frame(again, f, f).SerializeToString(&b);
    ASSERT_TRUE(restarted->send(b));
  }
  h.wait_updates("victim", 57 + 7);
  const auto ups = h.of("victim");
  ASSERT_EQ(ups.size(), 64u);
  EXPECT_EQ(ups.back().session(), 2u);
  EXPECT_EQ(h.node().counters().streams_closed, 1u);  // the old session ended (restart)
}

// docs/pipeline.md, "Memory": the worst case the configuration allows, driven. --max-streams streams, each
// with the biggest description a datagram carries (512 joints, long names) at the highest rate
// (10000 Hz: the longest window, 20000 samples), each at another rate (every stream its own
// analyzer: the cache holds its 8 and each stream keeps its own alive).
TEST(Node, WorstCaseMemoryWithinTheReadmeFormula) {
  kn::NodeConfig cfg;
  cfg.threads = 1;
  cfg.udp = {"127.0.0.1:0"};
  cfg.pub = "tcp://127.0.0.1:0";
  cfg.max_streams = 64;
  kn::Node node(cfg, test_model(cfg.pipeline));
  SentClip c = sent_clip(cmu("walk/35_02.bvh"), "big", 1);
  const std::size_t real = c.info.joint_names.size();
  while (c.info.joint_names.size() < ks::kMaxJoints) {
    c.info.joint_names.push_back("padding_joint_with_a_long_name_" +
                                 std::to_string(c.info.joint_names.size()) + std::string(60, 'x'));
    c.info.parents.push_back(0);
  }
  for (auto& p : c.positions)
    for (std::size_t j = real; j < ks::kMaxJoints; ++j) p.insert(p.end(), {p[0], p[1], p[2]});
  const double before = rss_mb();
  std::size_t description_bytes = 0;
  for (std::size_t k = 0; k < cfg.max_streams; ++k) {
    c.info.stream_id = "big" + std::to_string(k);
    c.info.rate_hz = 10000.0 - double(k);
    const std::string d = description(c.info).SerializeAsString();
    description_bytes = d.size();
    node.ingest(d, ks::now_ns());
    for (std::uint64_t f = 0; f < 3; ++f)
      node.ingest(frame(c, f, f).SerializeAsString(), ks::now_ns());
  }
  ASSERT_EQ(node.counters().frames_in, 3 * cfg.max_streams);  // every stream was taken
  ASSERT_LT(description_bytes, ks::kMaxMessageBytes);
  const double grown = rss_mb() - before;
  // docs/pipeline.md, "Memory": per stream 2 D + 16 W + 256 J + 64 KB; per analyzer (here one per stream, at most
  // 8 more in the thread's cache) 56 F + 8 W + 16 KB.
  const double window = 2.0 * 10000, fft = 32768, joints = double(ks::kMaxJoints);
  const double per_stream = 2.0 * double(description_bytes) + 16 * window + 256 * joints + 64e3;
  const double per_analyzer = 56 * fft + 8 * window + 16e3;
  const double bound_mb =
      (double(cfg.max_streams) * (per_stream + per_analyzer) + 8 * per_analyzer) / (1 << 20);
  RecordProperty("rss_growth_mb", sci(grown));
  RecordProperty("bound_mb", sci(bound_mb));
  std::printf("worst case: %zu streams, RSS +%.1f MB, formula %.1f MB (%.0f KB a stream)\n",
              cfg.max_streams, grown, bound_mb, grown * 1024 / double(cfg.max_streams));
  EXPECT_LT(grown, bound_mb);
  EXPECT_GT(grown, 0.3 * bound_mb);  // the formula is a bound, not a guess far above it
}

// The SUB input (--zmq-sub): the node connects to a sender's PUB and takes its messages like
// datagrams. PUB/SUB drops what is sent before the subscription reaches the sender, so the
// description is repeated (as senders do) until the stream is open; then every frame counts.
TEST(Node, TakesFramesFromAZeroMqPublisher) {
  zmq::context_t ctx(1);
  zmq::socket_t pub(ctx, zmq::socket_type::pub);
  pub.set(zmq::sockopt::sndhwm, 100000);
  pub.bind("tcp://127.0.0.1:*");
  kn::NodeConfig cfg;
  cfg.zmq_sub = {pub.get(zmq::sockopt::last_endpoint)};
  NodeHarness h(cfg);
  const SentClip c = sent_clip(cmu("walk/35_02.bvh"), "over-zmq", 2);
  auto send = [&](const wire::Envelope& e) {
    const std::string b = e.SerializeAsString();
    ASSERT_TRUE(pub.send(zmq::buffer(b), zmq::send_flags::none));
  };
  const auto until = std::chrono::steady_clock::now() + 5s;
  while (std::chrono::steady_clock::now() < until &&
         !(h.status() && h.status()->active_streams() == 1)) {
    send(description(c.info));
    h.poll(50ms);
  }
  ASSERT_TRUE(h.status() && h.status()->active_streams() == 1) << "the stream never opened";
  const std::size_t n = c.positions.size();
  for (std::size_t f = 0; f < n; ++f) send(frame(c, f, f));
  h.wait_updates("over-zmq", n - 3);
  EXPECT_EQ(h.of("over-zmq").size(), n - 3);
  EXPECT_EQ(h.node().counters().frames_in, n);
  EXPECT_EQ(h.drops(ks::DropReason::no_description), 0u);
}
