// One CPU for a light node (stream/colocation.hpp): when the policy pins and lets go, and what
// the pinning does to real threads (a ZeroMQ context's I/O thread, the calling thread), read
// back from the kernel.
#include "node/colocation.hpp"

#include <gtest/gtest.h>
#include <sched.h>

#include <chrono>
#include <thread>
#include <zmq.hpp>

namespace kn = kinespec::node;
using Policy = kn::ColocationPolicy;
using Action = Policy::Action;
using namespace std::chrono_literals;

namespace {

/// Feeds `policy` a load window of `rate` messages a second every 10 ms for `d`; the actions.
std::vector<Action> feed(Policy& policy, Policy::clock::time_point& t, double rate,
                         Policy::clock::duration d) {
  std::vector<Action> out;
  for (const auto end = t + d; t < end; t += 10ms)
    if (const Action a = policy.on_load(rate, t); a != Action::none) out.push_back(a);
  return out;
}

int cpus_of(pid_t tid) {
  cpu_set_t s;
  CPU_ZERO(&s);
  if (::sched_getaffinity(tid, sizeof s, &s) != 0) return -1;
  return CPU_COUNT(&s);
}

}  // namespace

TEST(ColocationPolicy, PinsAfterASecondLightAndLetsGoAtTheFirstHeavyWindow) {
  Policy p;
  auto t = Policy::clock::time_point{} + 1h;
  EXPECT_TRUE(feed(p, t, 6000, 990ms).empty());
  EXPECT_FALSE(p.pinned());
  EXPECT_EQ(feed(p, t, 6000, 20ms), std::vector<Action>{Action::pin});
  EXPECT_TRUE(p.pinned());
  // between light and heavy: stays pinned
  EXPECT_TRUE(feed(p, t, 15000, 2s).empty());
  EXPECT_TRUE(p.pinned());
  // one heavy window lets go
  EXPECT_EQ(feed(p, t, 25000, 10ms), std::vector<Action>{Action::unpin});
  EXPECT_FALSE(p.pinned());
  // a second light again, broken by a window that is not light: the second starts again
  EXPECT_TRUE(feed(p, t, 0, 700ms).empty());
  EXPECT_TRUE(feed(p, t, 12000, 10ms).empty());
  EXPECT_TRUE(feed(p, t, 0, 990ms).empty());
  EXPECT_EQ(feed(p, t, 0, 20ms), std::vector<Action>{Action::pin});
}

TEST(ColocationPolicy, AContendedCpuIsLeftForTheBackOff) {
  Policy p;
  auto t = Policy::clock::time_point{} + 1h;
  ASSERT_EQ(feed(p, t, 100, 1010ms), std::vector<Action>{Action::pin});
  EXPECT_FALSE(p.due_check(t));
  t += Policy::kCheckPeriod;
  ASSERT_TRUE(p.due_check(t));
  EXPECT_EQ(p.on_wait(Policy::kContendedWaitUs / 2, t), Action::none);  // the I/O thread's turn
  EXPECT_FALSE(p.due_check(t));
  EXPECT_EQ(p.on_wait(-1, t), Action::none);  // the kernel does not say: nothing to go by
  t += Policy::kCheckPeriod;
  EXPECT_EQ(p.on_wait(Policy::kContendedWaitUs * 3, t), Action::unpin);
  EXPECT_FALSE(p.pinned());
  EXPECT_FALSE(p.due_check(t + 1h));
  // light all through the back-off: pinned again only after it
  const auto back = t + Policy::kBackOff;
  EXPECT_TRUE(feed(p, t, 100, Policy::kBackOff - 10ms).empty());
  EXPECT_EQ(feed(p, t, 100, 20ms), std::vector<Action>{Action::pin});
  EXPECT_GE(t, back);
}

TEST(ColocationPolicy, GivenUpItNeverPins) {
  Policy p;
  auto t = Policy::clock::time_point{} + 1h;
  ASSERT_EQ(feed(p, t, 0, 1010ms), std::vector<Action>{Action::pin});
  p.give_up();
  EXPECT_FALSE(p.pinned());
  EXPECT_TRUE(feed(p, t, 0, 5s).empty());
}

// The I/O thread of a context named with ZMQ_THREAD_NAME_PREFIX and the calling thread end on
// the CPU the caller was on, and get their CPU sets back; another context's thread is left.
TEST(ThreadColocation, PinsTheContextsIoThreadBesideTheCallerAndPutsThemBack) {
  const int all = cpus_of(0);
  if (all < 2) GTEST_SKIP() << "this process may run on one CPU only";
  zmq::context_t ctx(1), other(1);
  ASSERT_EQ(zmq_ctx_set(ctx.handle(), ZMQ_THREAD_NAME_PREFIX, 4321), 0);
  zmq::socket_t pub(ctx, zmq::socket_type::pub), pub2(other, zmq::socket_type::pub);
  pub.bind("tcp://127.0.0.1:*");  // (the I/O thread starts with the first socket)
  pub2.bind("tcp://127.0.0.1:*");
  kn::ThreadColocation c(4321);
  // (the I/O thread names itself once it runs)
  auto io = c.io_threads();
  for (const auto until = std::chrono::steady_clock::now() + 5s;
       io.empty() && std::chrono::steady_clock::now() < until; io = c.io_threads())
    std::this_thread::sleep_for(1ms);
  ASSERT_EQ(io.size(), 1u);
  EXPECT_TRUE(kn::ThreadColocation(1234).io_threads().empty());
  std::thread([&] {
    const int cpu = c.pin();
    ASSERT_GE(cpu, 0);
    EXPECT_TRUE(c.pinned());
    EXPECT_EQ(cpus_of(0), 1);
    EXPECT_EQ(::sched_getcpu(), cpu);
    cpu_set_t s;
    ASSERT_EQ(::sched_getaffinity(io[0], sizeof s, &s), 0);
    EXPECT_EQ(CPU_COUNT(&s), 1);
    EXPECT_TRUE(CPU_ISSET(cpu, &s));
    EXPECT_EQ(c.pin(), -1);  // (once)
    EXPECT_GE(c.mean_run_queue_wait_us(), 0.0);
    c.unpin();
    EXPECT_EQ(cpus_of(0), all);
  }).join();
  EXPECT_FALSE(c.pinned());
  EXPECT_EQ(cpus_of(io[0]), all);
}

TEST(ThreadColocation, NothingToBeBesideIsNoPin) {
  if (cpus_of(0) < 2) GTEST_SKIP() << "this process may run on one CPU only";
  kn::ThreadColocation c(4322);  // no context has this name
  EXPECT_EQ(c.pin(), -1);
  EXPECT_FALSE(c.pinned());
  EXPECT_EQ(cpus_of(0), cpus_of(::getpid()));
}
