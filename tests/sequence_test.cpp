// SequenceTracker: the verdict on every frame number of one stream, without a node.
#include <gtest/gtest.h>

#include "stream/sequence_tracker.hpp"

namespace ks = kinespec::stream;
using Tracker = ks::SequenceTracker;

namespace {

Tracker at_120hz() {
  return Tracker(Tracker::Limits::for_stream(120.0, /*max_bridge_s=*/0.1, /*timeout_s=*/5.0));
}

bool accepted(const Tracker::Verdict& v) { return !v.drop; }

}  // namespace

TEST(SequenceTracker, LimitsFollowTheRate) {
  const auto l = Tracker::Limits::for_stream(120.0, 0.1, 5.0);
  EXPECT_EQ(l.max_bridge, 12u);                                            // 0.1 s
  EXPECT_EQ(l.restart_jump, 240u);                                         // 2 s
  EXPECT_EQ(l.max_jump, 720u);                                             // timeout + 1 s
  EXPECT_EQ(Tracker::Limits::for_stream(120.0, 0.1, 0.2).max_jump, 240u);  // at least 1 s + 1 s
}

TEST(SequenceTracker, InOrderFramesAreAccepted) {
  Tracker t = at_120hz();
  for (std::uint64_t s = 100; s < 200; ++s) {
    const auto v = t.next(s);
    ASSERT_TRUE(accepted(v)) << s;
    EXPECT_FALSE(v.restart_window);
    EXPECT_EQ(v.missing, 0u);
  }
  EXPECT_EQ(t.last(), 199u);
}

TEST(SequenceTracker, DuplicatesNewestAndRecent) {
  Tracker t = at_120hz();
  for (std::uint64_t s = 0; s < 100; ++s) ASSERT_TRUE(accepted(t.next(s)));
  EXPECT_EQ(t.next(99).drop, ks::DropReason::duplicate);  // the newest again
  EXPECT_EQ(t.next(50).drop, ks::DropReason::duplicate);  // seen, within the last 64
  EXPECT_EQ(t.next(30).drop, ks::DropReason::late);       // older than 64 back: late
  EXPECT_EQ(t.last(), 99u);
}

TEST(SequenceTracker, AFrameThatNeverCameIsLateNotDuplicate) {
  Tracker t = at_120hz();
  ASSERT_TRUE(accepted(t.next(10)));
  const auto v = t.next(13);  // 11 and 12 missing
  ASSERT_TRUE(accepted(v));
  EXPECT_EQ(v.missing, 2u);
  EXPECT_EQ(t.next(12).drop, ks::DropReason::late);  // out of order, never seen
  EXPECT_EQ(t.next(10).drop, ks::DropReason::duplicate);
}

TEST(SequenceTracker, GapsAreBridgedUpToTheLimitThenRestart) {
  Tracker t = at_120hz();
  ASSERT_TRUE(accepted(t.next(0)));
  auto v = t.next(13);  // 12 missing: bridged
  EXPECT_FALSE(v.restart_window);
  EXPECT_EQ(v.missing, 12u);
  v = t.next(27);  // 13 missing: window restarts
  ASSERT_TRUE(accepted(v));
  EXPECT_TRUE(v.restart_window);
  EXPECT_EQ(v.missing, 0u);
}

// A sender that starts counting at 0 again within one session: one low number alone is no
// restart (a replayed or stray frame would freeze the stream: every honest frame after it was
// late); low numbers that run on are a new epoch after kEpochFrames of them.
TEST(SequenceTracker, CountingFromZeroAgainIsANewEpochNotOneLowNumber) {
  Tracker t = at_120hz();
  for (std::uint64_t s = 0; s < 1000; ++s) ASSERT_TRUE(accepted(t.next(s)));
  EXPECT_EQ(t.next(3).drop, ks::DropReason::late);  // alone: refused
  EXPECT_TRUE(accepted(t.next(1000)));              // the stream goes on
  std::uint64_t s = 0;
  for (unsigned k = 0; k < Tracker::kEpochFrames; ++k, ++s)
    EXPECT_EQ(t.next(s).drop, ks::DropReason::late);
  const auto v = t.next(s);
  ASSERT_TRUE(accepted(v));
  EXPECT_TRUE(v.new_epoch);
  EXPECT_EQ(t.last(), s);
  EXPECT_TRUE(accepted(t.next(s + 1)));
  EXPECT_EQ(t.next(s).drop, ks::DropReason::duplicate);
  // far back but not near 0: late (a new epoch only when it runs on)
  Tracker u = at_120hz();
  for (std::uint64_t q = 0; q < 1000; ++q) ASSERT_TRUE(accepted(u.next(q)));
  EXPECT_EQ(u.next(500).drop, ks::DropReason::late);
  // near 0 but not far back (the stream is young): late
  Tracker w = at_120hz();
  for (std::uint64_t q = 0; q < 100; ++q) ASSERT_TRUE(accepted(w.next(q)));
  EXPECT_EQ(w.next(3).drop, ks::DropReason::late);
}

TEST(SequenceTracker, AbsurdJumpsAloneAreRefusedAndNeverAdopted) {
  Tracker t = at_120hz();
  ASSERT_TRUE(accepted(t.next(10)));
  EXPECT_EQ(t.next(std::uint64_t(1) << 63).drop, ks::DropReason::sequence_jump);
  EXPECT_EQ(t.next(10 + 721).drop, ks::DropReason::sequence_jump);  // one past max_jump
  EXPECT_EQ(t.last(), 10u);
  const auto v = t.next(11);  // the honest stream goes on
  ASSERT_TRUE(accepted(v));
  EXPECT_FALSE(v.restart_window);
  const auto far = t.next(11 + 720);  // exactly max_jump ahead: accepted, window restarts
  ASSERT_TRUE(accepted(far));
  EXPECT_TRUE(far.restart_window);
}

// A playback seeked forward (QTM, Motive: +100000 frames) and going on from there: its first
// kEpochFrames frames are refused, the next one starts a new epoch (the window restarts), and
// the stream runs on. Before, every frame after the jump was sequence_jump: frozen for good.
TEST(SequenceTracker, AForwardSeekIsFollowedAsANewEpoch) {
  Tracker t = at_120hz();
  for (std::uint64_t s = 0; s < 50; ++s) ASSERT_TRUE(accepted(t.next(s)));
  std::uint64_t s = 100050;
  for (unsigned k = 0; k < Tracker::kEpochFrames; ++k, ++s)
    EXPECT_EQ(t.next(s).drop, ks::DropReason::sequence_jump) << k;
  const auto v = t.next(s++);
  ASSERT_TRUE(accepted(v));
  EXPECT_TRUE(v.new_epoch);
  EXPECT_TRUE(v.restart_window);
  for (unsigned k = 0; k < 100; ++k, ++s) {
    const auto w = t.next(s);
    ASSERT_TRUE(accepted(w));
    EXPECT_FALSE(w.restart_window);
  }
  EXPECT_EQ(t.next(s - 150).drop, ks::DropReason::late);  // the epoch is the stream now
  // gaps within the bridge limit still make a run (a lossy link after the seek)
  Tracker u = at_120hz();
  ASSERT_TRUE(accepted(u.next(0)));
  std::uint64_t g = 50000;
  for (unsigned k = 0; k < Tracker::kEpochFrames; ++k, g += 3) EXPECT_TRUE(u.next(g).drop);
  EXPECT_TRUE(u.next(g).new_epoch);
}

TEST(SequenceTracker, ABackwardSeekIsFollowedAsANewEpoch) {
  Tracker t = at_120hz();
  for (std::uint64_t s = 5000; s < 5050; ++s) ASSERT_TRUE(accepted(t.next(s)));
  std::uint64_t s = 1000;  // far behind, and not a restart at 0
  for (unsigned k = 0; k < Tracker::kEpochFrames; ++k, ++s)
    EXPECT_EQ(t.next(s).drop, ks::DropReason::late) << k;
  EXPECT_TRUE(t.next(s).new_epoch);
  EXPECT_TRUE(accepted(t.next(s + 1)));
}

// Far frames that do not follow each other, or that the honest stream interleaves (a forged
// frame a frame), never take the stream over.
TEST(SequenceTracker, ForgedFarFramesNeverFreezeTheHonestStream) {
  Tracker t = at_120hz();
  for (std::uint64_t s = 0; s < 1000; ++s) {
    ASSERT_TRUE(accepted(t.next(s))) << s;
    EXPECT_EQ(t.next(1000000 + s).drop, ks::DropReason::sequence_jump);
  }
  for (std::uint64_t k = 0; k < 100; ++k)  // far, but each 1000 past the one before
    EXPECT_EQ(t.next(2000000 + 1000 * k).drop, ks::DropReason::sequence_jump);
  EXPECT_TRUE(accepted(t.next(1000)));
  EXPECT_FALSE(t.next(1001).restart_window);
}

TEST(SequenceTracker, TheFirstFrameIsAcceptedWhateverItsNumber) {
  Tracker t = at_120hz();
  const auto v = t.next(std::uint64_t(1) << 62);
  ASSERT_TRUE(accepted(v));
  EXPECT_FALSE(v.restart_window);
  EXPECT_EQ(v.missing, 0u);
}
