// room::OscOut on a real loopback socket: an update's bundle arrives with its stream's address;
// a stream id the node would refuse (`*`, `{a,b}`, a NUL) is never made into an OSC address
// (it would be a pattern reaching other streams' receivers), counted as an error instead; the
// per-stream thinning lets through at most one bundle per 1 / max_hz.
#include "room/osc.hpp"

#include <gtest/gtest.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <string>
#include <vector>

#include "kinespec.pb.h"

namespace {
struct Receiver {
  int fd = ::socket(AF_INET, SOCK_DGRAM, 0);
  std::uint16_t port = 0;
  Receiver() {
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    ::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a);
    socklen_t n = sizeof a;
    ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &n);
    port = ntohs(a.sin_port);
  }
  ~Receiver() { ::close(fd); }
  /// The next datagram within `ms`, or "".
  std::string next(int ms = 1000) {
    pollfd p{fd, POLLIN, 0};
    if (::poll(&p, 1, ms) != 1) return "";
    char b[65536];
    const ssize_t n = ::recv(fd, b, sizeof b, 0);
    return n > 0 ? std::string(b, std::size_t(n)) : "";
  }
};
kinespec::wire::FeatureUpdate update(const std::string& id) {
  kinespec::wire::FeatureUpdate u;
  u.set_stream_id(id);
  u.set_label("walk");
  return u;
}
}  // namespace

TEST(OscOut, StreamIdsThatAreNoOscAddressAreNotSent) {
  Receiver r;
  kinespec::room::OscOut out("127.0.0.1:" + std::to_string(r.port), 0);
  const auto now = std::chrono::steady_clock::now();
  ASSERT_TRUE(out.send(update("dancer_a"), now));
  const std::string got = r.next();
  ASSERT_EQ(got.rfind("#bundle", 0), 0u);
  EXPECT_NE(got.find("/kinespec/dancer_a/label"), std::string::npos);
  for (const std::string& id :
       std::vector<std::string>{"*", "{a,b}", "a[0]", std::string("a\0b", 3), "a/b", ""})
    EXPECT_FALSE(out.send(update(id), now)) << id;
  EXPECT_EQ(out.errors(), 6u);
  EXPECT_EQ(r.next(200), "");  // none of them went out
}

TEST(OscOut, ThinnedPerStream) {
  Receiver r;
  kinespec::room::OscOut out("127.0.0.1:" + std::to_string(r.port), 10);  // 100 ms apart
  const auto t0 = std::chrono::steady_clock::now();
  ASSERT_TRUE(out.send(update("a"), t0));
  ASSERT_TRUE(out.send(update("a"), t0 + std::chrono::milliseconds(50)));  // thinned
  ASSERT_TRUE(out.send(update("b"), t0 + std::chrono::milliseconds(50)));  // its own stream
  ASSERT_TRUE(out.send(update("a"), t0 + std::chrono::milliseconds(101)));
  EXPECT_EQ(out.sent(), 3u);
  int bundles = 0;
  while (!r.next(200).empty()) ++bundles;
  EXPECT_EQ(bundles, 3);
}

// The rate holds on average: a 120 Hz stream thinned to 30 a second gives 30 bundles a second,
// and a stream that arrives at 30 a second with a millisecond of jitter keeps every update (a
// rule of "at least 1 / max_hz since the last" dropped each one that came a little early: 26
// a second measured from a 120 Hz node, 18 from a node publishing at 30 Hz).
TEST(OscOut, ThinnedToTheRateOnAverage) {
  Receiver r;
  kinespec::room::OscOut out("127.0.0.1:" + std::to_string(r.port), 30);
  const auto t0 = std::chrono::steady_clock::now();
  const auto at = [&](double ms) {
    return t0 + std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                    std::chrono::duration<double, std::milli>(ms));
  };
  // 10 s at 120 Hz: 300 (one more where the last comes a quarter period early)
  for (int k = 0; k < 1200; ++k) ASSERT_TRUE(out.send(update("fast"), at(k * 1000.0 / 120)));
  const std::uint64_t fast = out.sent();
  EXPECT_GE(fast, 300u);
  EXPECT_LE(fast, 301u);
  for (int k = 0; k < 30; ++k)
    ASSERT_TRUE(out.send(update("jitter"), at(k * 1000.0 / 30 + (k % 2 ? -1.0 : 1.0))));
  EXPECT_EQ(out.sent(), fast + 30);  // (what is sent reaches a receiver: the test above)
}
