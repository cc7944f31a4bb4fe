// The parts of the node that need no socket: a Shard fed Envelope bytes and read through
// take_out(), the wire encoders (publish time appended to a serialised update, an unknown up
// axis), and the coalescing rule. KINESPEC_CMU_DIR overrides ../shared/cmu.
#include "node/shard.hpp"

#include <gtest/gtest.h>
#include <sys/eventfd.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <map>
#include <thread>

#include "node_helpers.hpp"
#include "node/node.hpp"

using namespace kinespec::test;
namespace kn = kinespec::node;
using namespace std::chrono_literals;

namespace {

/// A shard with the test model and its context, fed on the calling thread.
struct ShardRig {
  kl::Model model;
  kn::ModelSlot models;
  kn::ShardContext context;
  kn::ShardShared shared;
  kl::AnalyzerCache analyzers;
  std::unique_ptr<kn::Shard> shard;
  std::vector<kn::Outgoing> out;
  std::size_t out_count = 0;

  explicit ShardRig(kl::PipelineSettings s = {})
      : model(test_model(s)),
        models(std::make_shared<const kl::Model>(model)),
        analyzers(s.weights) {
    context.pipeline = s;
    context.models = &models;
    context.parts = model.needed_parts();
    context.settings_msg = ks::to_wire(s);
    shard = std::make_unique<kn::Shard>(context, shared);
  }
  void ingest(const wire::Envelope& e, std::uint64_t receive_ns = 1) {
    shard->ingest(e.SerializeAsString(), receive_ns, analyzers, 7);
  }
  /// The updates produced since the last call (parsed), in order.
  std::vector<wire::FeatureUpdate> updates() {
    shard->take_out(out, out_count);
    std::vector<wire::FeatureUpdate> v;
    for (std::size_t i = 0; i < out_count; ++i) {
      wire::FeatureUpdate u;
      EXPECT_TRUE(u.ParseFromString(out[i].body));
      EXPECT_EQ(out[i].topic, "f/" + u.stream_id());
      EXPECT_EQ(out[i].is_update, !u.ended());
      v.push_back(u);
    }
    out_count = 0;
    return v;
  }
  std::uint64_t drops(ks::DropReason r) const { return shard->counters().drops[std::size_t(r)]; }
};

}  // namespace

// Every update a shard makes for a stream carries exactly what a PerformerPipeline fed the same
// frames computes (same code on the same floats: equal to the last bit), with the frame's
// sequence and receive time, and the stream's end after its last update.
TEST(Shard, UpdatesAreThePipelinesOwn) {
  ShardRig rig;
  const SentClip c = sent_clip(cmu("walk/35_02.bvh"), "walker", 4);
  kl::PerformerPipeline direct(rig.context.pipeline, c.info.rate_hz, c.info.body_height, c.profile,
                               rig.model.needed_parts());
  kl::AnalyzerCache own(rig.context.pipeline.weights);
  const auto analyzer = own.get(direct.window_length(), direct.dt_s());
  rig.ingest(description(c.info));
  std::vector<kl::PipelineOutput> expected;
  const std::size_t n = c.positions.size();
  ASSERT_GT(n, 100u);
  for (std::size_t f = 0; f < n; ++f) {
    rig.ingest(frame(c, f, f), 1000 + f);
    const auto o = direct.push(c.positions[f], c.quats[f].data(), 0, *analyzer);
    if (o.update) expected.push_back(o);
  }
  rig.shard->end_all("shutdown");
  const auto ups = rig.updates();
  ASSERT_EQ(ups.size(), expected.size() + 1);
  for (std::size_t i = 0; i < expected.size(); ++i) {
    EXPECT_EQ(ups[i].q1(), expected[i].features.q1) << i;
    EXPECT_EQ(ups[i].qc(), expected[i].features.qc) << i;
    EXPECT_EQ(ups[i].window_fill(), expected[i].fill) << i;
    EXPECT_EQ(ups[i].sequence(), n - expected.size() + i);  // updates from the 3rd frame on
    EXPECT_EQ(ups[i].receive_time_ns(), 1000 + ups[i].sequence());
  }
  EXPECT_TRUE(ups.back().ended());
  EXPECT_EQ(ups.back().end_reason(), "shutdown");
  EXPECT_EQ(rig.shard->counters().frames_in, n);
  EXPECT_EQ(rig.shared.active_streams.load(), 0u);
}

// A description whose joints match no skeleton profile is refused (bad_description) and gives
// its slot under --max-streams back; so does one whose pipeline cannot be built (a 6 Hz cut-off
// at 10 frames a second is above Nyquist). Their frames then have no description.
TEST(Shard, DescriptionsThatCannotBeServedAreRefused) {
  ShardRig rig;
  SentClip c = sent_clip(cmu("walk/35_02.bvh"), "odd", 1);
  ks::StreamInfo unknown = c.info;
  // names no profile knows and that say nothing (the automatic mapping, without a pose, cannot
  // read the topology either)
  for (std::size_t i = 0; i < unknown.joint_names.size(); ++i)
    unknown.joint_names[i] = std::string("j").append(std::to_string(i));
  unknown.profile_joints.clear();
  unknown.skeleton_profile.clear();
  rig.ingest(description(unknown));
  EXPECT_EQ(rig.drops(ks::DropReason::bad_description), 1u);
  EXPECT_EQ(rig.shared.active_streams.load(), 0u);
  EXPECT_TRUE(rig.shard->stream_ids().empty());

  ks::StreamInfo slow = c.info;
  slow.stream_id = "slow";
  slow.rate_hz = 10;
  rig.ingest(description(slow));
  EXPECT_EQ(rig.drops(ks::DropReason::bad_description), 2u);
  EXPECT_EQ(rig.shared.active_streams.load(), 0u);
  c.info.stream_id = "slow";
  rig.ingest(frame(c, 0, 0));
  EXPECT_EQ(rig.drops(ks::DropReason::no_description), 1u);
  EXPECT_TRUE(rig.updates().empty());
}

// The node appends publish_time_ns to an update serialised without it: the result parses as
// the update with that field set and every other field as encoded.
TEST(Wire, PublishTimeAppendedToAnUpdate) {
  const std::string names[] = {"a", "b"};
  const double distances[] = {1.5, 2.5};
  ks::UpdateContent c;
  c.stream_id = "s1";
  c.session = 3;
  c.sequence = 99;
  c.q1 = -1.25;
  c.qc = 4.5;
  c.label = "walk";
  c.distance_names = names;
  c.distances = distances;
  wire::FeatureUpdate scratch;
  std::string body;
  ks::encode_update(c, ks::to_wire(ks::PipelineSettings{}), scratch, body);
  wire::FeatureUpdate before;
  ASSERT_TRUE(before.ParseFromString(body));
  EXPECT_EQ(before.publish_time_ns(), 0u);
  ks::append_publish_time(body, 1234567890123456789ull);
  wire::FeatureUpdate after;
  ASSERT_TRUE(after.ParseFromString(body));
  EXPECT_EQ(after.publish_time_ns(), 1234567890123456789ull);
  after.clear_publish_time_ns();
  EXPECT_EQ(after.SerializeAsString(), before.SerializeAsString());
  EXPECT_EQ(after.sequence(), 99u);
  EXPECT_EQ(after.label(), "walk");
  ASSERT_EQ(after.distances_size(), 2);
  EXPECT_EQ(after.distances(1).name(), "b");
  EXPECT_EQ(after.distances(1).distance(), 2.5);
}

// proto3 enums are open: an up axis outside UP_Y, UP_Z, UP_X arrives as a number and is refused
// with the reason, instead of being read as some axis.
TEST(Wire, AnUnknownUpAxisIsRefused) {
  const SentClip c = sent_clip(cmu("walk/35_02.bvh"), "up", 1);
  auto e = description(c.info);
  std::string why;
  ASSERT_TRUE(ks::from_wire(e.description(), &why).has_value()) << why;
  e.mutable_description()->set_up_axis(static_cast<wire::UpAxis>(7));
  EXPECT_FALSE(ks::from_wire(e.description(), &why).has_value());
  EXPECT_NE(why.find("up_axis 7"), std::string::npos) << why;
  e.mutable_description()->set_up_axis(wire::UP_Z);
  const auto z = ks::from_wire(e.description(), &why);
  ASSERT_TRUE(z.has_value());
  EXPECT_EQ(z->up_axis, wire::UP_Z);
}

// A description's profile_joints: none, or one joint per role, each a joint of the stream.
TEST(Wire, ProfileJointsAreChecked) {
  const SentClip c = sent_clip(cmu("walk/35_02.bvh"), "pj", 1);
  ASSERT_EQ(c.info.profile_joints.size(), km::kProfileRoles);  // replay sends its mapping
  std::string why;
  const auto back = ks::from_wire(description(c.info).description(), &why);
  ASSERT_TRUE(back.has_value()) << why;
  EXPECT_EQ(back->profile_joints, c.info.profile_joints);
  ks::StreamInfo short_one = c.info;
  short_one.profile_joints.pop_back();
  EXPECT_FALSE(ks::from_wire(description(short_one).description(), &why).has_value());
  EXPECT_NE(why.find("19 profile_joints (need 0 or 20)"), std::string::npos) << why;
  ks::StreamInfo outside = c.info;
  outside.profile_joints[3] = int(c.info.joint_names.size());
  EXPECT_FALSE(ks::from_wire(description(outside).description(), &why).has_value());
  EXPECT_NE(why.find("is not a joint"), std::string::npos) << why;
}

// Another studio's skeleton (bandai-1: 6-channel joints, names of its own) is labelled by the
// node: mapped by its names when the sender sends no mapping, and through the sender's
// profile_joints when its names say nothing (a hand-written --profile): the same updates.
TEST(Shard, AnotherStudiosSkeletonIsServed) {
  ShardRig rig;
  const SentClip c = sent_clip(bandai("dataset-1_walk_normal_001.bvh"), "sender", 1);
  ASSERT_EQ(c.profile.name, "auto-names");
  SentClip by_names = c, anonymous = c;
  by_names.info.stream_id = "by_names";
  by_names.info.profile_joints.clear();
  by_names.info.skeleton_profile.clear();
  anonymous.info.stream_id = "anonymous";
  for (std::size_t i = 0; i < anonymous.info.joint_names.size(); ++i)
    anonymous.info.joint_names[i] = std::string("j").append(std::to_string(i));
  anonymous.info.skeleton_profile = "file:profile.txt";
  const std::array<const SentClip*, 3> all = {&c, &by_names, &anonymous};
  for (const SentClip* s : all) rig.ingest(description(s->info));
  EXPECT_EQ(rig.drops(ks::DropReason::bad_description), 0u);
  ASSERT_EQ(rig.shard->stream_ids().size(), 3u);
  std::map<std::string, std::vector<double>> q1;
  for (std::size_t f = 0; f < c.positions.size(); ++f) {
    for (const SentClip* s : all) rig.ingest(frame(*s, f, f));
    for (const auto& u : rig.updates()) q1[u.stream_id()].push_back(u.q1());
  }
  ASSERT_GT(q1["sender"].size(), 150u);
  EXPECT_EQ(q1["by_names"], q1["sender"]);
  EXPECT_EQ(q1["anonymous"], q1["sender"]);
  // a walk at CMU walks' intensity (their q1 1.7-2; 5.7 when the bones were read twice their
  // length and the height from a rest pose lying along +X: 12x the speed, 2 ln 12 = 5 more)
  auto sorted = q1["sender"];
  std::sort(sorted.begin(), sorted.end());
  const double median = sorted[sorted.size() / 2];
  EXPECT_GT(median, 1.0);
  EXPECT_LT(median, 3.0);
}

// Pending updates go out when the inputs are idle, when 64 are pending, when coalescing is off,
// or when the oldest has waited coalesce_us; never with nothing pending.
TEST(Coalescing, WhenTheUpdatesGoOut) {
  using kn::coalesced_flush_due;
  EXPECT_FALSE(coalesced_flush_due(0, true, 1s, 200));
  EXPECT_TRUE(coalesced_flush_due(1, true, 0us, 200));  // idle inputs: at once
  EXPECT_FALSE(coalesced_flush_due(1, false, 199us, 200));
  EXPECT_TRUE(coalesced_flush_due(1, false, 200us, 200));
  EXPECT_FALSE(coalesced_flush_due(kn::kCoalesceMaxUpdates - 1, false, 0us, 200));
  EXPECT_TRUE(coalesced_flush_due(kn::kCoalesceMaxUpdates, false, 0us, 200));
  EXPECT_TRUE(coalesced_flush_due(1, false, 0us, 0));  // off
}

// The latency budget (--max-delay-us): a light load waits the whole budget for its batch, a
// heavy one (where batches form while the round before is analysed) not at all; 0 never waits.
TEST(Gathering, OnlyALightLoadWaitsForItsBatch) {
  using kn::gather_time;
  EXPECT_EQ(gather_time(2000, 6000), 2000us);  // 50 performers x 120 Hz: 12 a batch
  EXPECT_EQ(gather_time(2000, 0), 2000us);     // the first message after a quiet spell
  EXPECT_EQ(gather_time(300, kn::kBusyMessagesPerSecond), 300us);
  EXPECT_EQ(gather_time(2000, kn::kBusyMessagesPerSecond + 1), 0us);  // heavy load
  EXPECT_EQ(gather_time(0, 6000), 0us);                               // off
}

// ShardRunner's hand-over (shard_runner.hpp): a stream's frames staged round after round, each
// round's share either handed to the worker thread or claimed and run by the calling thread
// (the node's choice by share size, here alternated), come out as exactly the updates one shard
// fed on one thread makes, in order, none twice; stop() ends the stream after them.
TEST(ShardRunner, HandOverAndClaimKeepOrderAndEqualOneThread) {
  ShardRig rig;  // the reference: the same frames through one shard on this thread
  kn::ShardRunner runner(rig.context.pipeline.weights, rig.context, rig.shared);
  const int wake = ::eventfd(0, EFD_NONBLOCK | EFD_CLOEXEC);
  ASSERT_GE(wake, 0);
  std::atomic<bool> sleeping{false};
  runner.start(wake, sleeping);
  const SentClip c = sent_clip(cmu("walk/35_02.bvh"), "walker", 4);
  const auto stage = [&](const wire::Envelope& e, std::uint64_t t) {
    runner.stage(e.SerializeAsString(), t, 7);
    rig.ingest(e, t);
  };
  std::vector<kn::Outgoing> out;
  std::size_t out_count = 0;
  stage(description(c.info), 1);
  std::size_t handed = 0, claimed = 0;
  const std::size_t n = c.positions.size();
  for (std::size_t f = 0, round = 0; f < n; ++round) {
    for (std::size_t k = 0; k < 1 + round % 7 && f < n; ++k, ++f) stage(frame(c, f, f), 1000 + f);
    // every third round claimed, once the worker is idle (it ran the last hand-over)
    const auto claim = [&] {
      const auto until = std::chrono::steady_clock::now() + 2s;
      while (std::chrono::steady_clock::now() < until) {
        if (runner.try_claim(1000, out, out_count)) return true;  // its output first
        std::this_thread::sleep_for(100us);
      }
      return false;
    };
    if (round % 3 != 2) {
      runner.hand_over();
      ++handed;
    } else if (claim()) {
      runner.run_staged(rig.analyzers);
      runner.shard().take_out(out, out_count);
      runner.release();
      ++claimed;
    } else {
      runner.hand_over();  // the worker stayed busy: handed over after all
      ++handed;
    }
    runner.take_done(out, out_count);
  }
  runner.stop();  // runs what it was handed, then ends its streams
  runner.take_done(out, out_count);
  rig.shard->end_all("shutdown");
  const auto expected = rig.updates();
  ASSERT_EQ(out_count, expected.size());
  for (std::size_t i = 0; i < out_count; ++i) {
    wire::FeatureUpdate u;
    ASSERT_TRUE(u.ParseFromString(out[i].body));
    EXPECT_EQ(u.sequence(), expected[i].sequence()) << i;
    EXPECT_EQ(u.q1(), expected[i].q1()) << i;
    EXPECT_EQ(u.qc(), expected[i].qc()) << i;
    EXPECT_EQ(u.ended(), expected[i].ended()) << i;
  }
  EXPECT_GT(handed, 10u);
  EXPECT_GT(claimed, 5u);
  EXPECT_EQ(runner.counters().frames_in, n);
  ::close(wake);
}
