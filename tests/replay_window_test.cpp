// Signed datagrams (stream/datagram_keys.hpp): the trailer's fields round-trip through sign()
// and open(), and the node's ReplayWindow takes each datagram once and only fresh - in order,
// reordered within its 1024, refused when seen, too old to know, stale, from the future or from
// before the node started; senders and keys apart.
#include <gtest/gtest.h>
#include <sys/stat.h>

#include <cstdio>
#include <fstream>
#include <string>

#include "stream/datagram_keys.hpp"
#include "stream/wire.hpp"

namespace ks = kinespec::stream;
using Window = ks::ReplayWindow;

namespace {
constexpr std::uint64_t kS = 1'000'000'000ull;
ks::DatagramKeys::Signed at(std::uint64_t counter, std::uint64_t clock, std::uint64_t sender = 7,
                            std::size_t key = 0) {
  return {{}, key, sender, counter, clock};
}
}  // namespace

TEST(DatagramKeys, SignAndOpenCarryTheSenderCounterAndClock) {
  const std::string path = testing::TempDir() + "/k.keys";
  {
    std::ofstream f(path);
    f << ks::DatagramKeys::generate_line("a");
  }
  ::chmod(path.c_str(), 0600);
  auto keys = ks::DatagramKeys::load(path);
  std::string a = "envelope", b = "envelope";
  keys.sign(a);
  keys.sign(b);
  ASSERT_EQ(a.size(), 8 + ks::DatagramKeys::kTrailerBytes);
  const auto sa = keys.open(a), sb = keys.open(b);
  ASSERT_TRUE(sa && sb);
  EXPECT_EQ(sa->envelope, "envelope");
  EXPECT_EQ(sa->sender, sb->sender);
  EXPECT_NE(sa->sender, 0u);
  EXPECT_EQ(sb->counter, sa->counter + 1);
  const std::uint64_t now = ks::now_ns();
  EXPECT_LT(now - sa->clock_ns, 5 * kS);
  a[a.size() - 30] ^= 1;  // the counter or clock changed: the tag no longer fits
  EXPECT_FALSE(keys.open(a));
  std::remove(path.c_str());
}

TEST(ReplayWindow, EachCounterOnceInOrderOrNot) {
  const std::uint64_t t0 = 100 * kS;
  Window w(t0);
  for (std::uint64_t c = 0; c < 100; ++c) ASSERT_TRUE(w.take(at(c, t0), t0)) << c;
  EXPECT_FALSE(w.take(at(99, t0), t0));   // the newest again
  EXPECT_FALSE(w.take(at(5, t0), t0));    // an old one again
  EXPECT_TRUE(w.take(at(2000, t0), t0));  // ahead: a gap (lost datagrams) is fine
  EXPECT_TRUE(w.take(at(1990, t0), t0));  // reordered within the window: once
  EXPECT_FALSE(w.take(at(1990, t0), t0));
  EXPECT_FALSE(w.take(at(2000 - 1024, t0), t0));  // below the window: cannot know, refused
  EXPECT_TRUE(w.take(at(2000 - 1023, t0), t0));
  EXPECT_TRUE(w.take(at(2065, t0), t0));   // shifts by 65 (across a word)
  EXPECT_FALSE(w.take(at(1990, t0), t0));  // still remembered after the shift
  EXPECT_TRUE(w.take(at(1991, t0), t0));
  EXPECT_TRUE(w.take(at(5, t0, /*sender=*/8), t0));  // another sender
  EXPECT_TRUE(w.take(at(5, t0, 7, /*key=*/1), t0));  // another key
}

TEST(ReplayWindow, OnlyFreshAndNotFromBeforeTheNodeStarted) {
  const std::uint64_t started = 1000 * kS;
  Window w(started);
  const std::uint64_t now = started + 60 * kS;
  EXPECT_FALSE(w.take(at(0, now - 6 * kS), now));  // stale
  EXPECT_FALSE(w.take(at(1, now + 6 * kS), now));  // from the future
  EXPECT_TRUE(w.take(at(2, now - 4 * kS), now));   // within the skew
  Window fresh(started);  // a node that just started: what was captured before is refused
  EXPECT_FALSE(fresh.take(at(0, started - 6 * kS), started + kS));
  EXPECT_TRUE(fresh.take(at(1, started - 4 * kS), started));  // (clock skew allowed)
}
