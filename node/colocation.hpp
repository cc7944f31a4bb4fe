#pragma once
// One CPU for a light node: its receiving thread and ZeroMQ's I/O thread side by side.
//
// At light load a round ends with a send that wakes ZeroMQ's I/O thread. Left to the
// scheduler, that thread often runs on another CPU, and the wake-up (an inter-processor
// interrupt to an idle, halted CPU; under a hypervisor, a VM exit on each side) costs more than
// the I/O thread's work: on the project's 2-core VM, 50 performers x 120 Hz took 17-18 us of node
// CPU a frame free and 14 us with the two threads on one CPU in a slow phase of the VM, 11.4 and
// 10.6 us in a fast one (bench/README, "One core for a light node", "One CPU by itself at light
// load"). Under heavy load one CPU is not enough for both, and a pinned thread cannot move
// away from another busy program. So the node pins them only while it is light and the CPU it
// is on is free for it, and lets them go as soon as either stops being true.
#include <sched.h>
#include <sys/types.h>

#include <chrono>
#include <cstdint>
#include <vector>

namespace kinespec::node {

/// When to pin and when to let go (no system calls: ThreadColocation does them).
class ColocationPolicy {
 public:
  using clock = std::chrono::steady_clock;
  enum class Action { none, pin, unpin };

  /// Pinned only after the load stayed under this for kSettle...
  static constexpr double kLightMessagesPerSecond = 10000;
  /// ...and let go as soon as one load window (10 ms) is over this (node.hpp's
  /// kBusyMessagesPerSecond: where rounds stop waiting for the latency budget).
  static constexpr double kHeavyMessagesPerSecond = 20000;
  static constexpr auto kSettle = std::chrono::seconds(1);
  /// While pinned, the receiving thread's mean wait for its CPU (run queue) per time it ran
  /// is looked at this often; over kContendedWaitUs another program shares that CPU, and the
  /// node lets go for kBackOff before it tries again.
  static constexpr auto kCheckPeriod = std::chrono::milliseconds(250);
  static constexpr double kContendedWaitUs = 50;
  static constexpr auto kBackOff = std::chrono::seconds(30);

  /// Every load window: the messages a second over it.
  Action on_load(double messages_per_s, clock::time_point now);
  /// While pinned, every kCheckPeriod (due_check()): the mean run-queue wait per run since the
  /// last check, in microseconds.
  Action on_wait(double mean_wait_us, clock::time_point now);
  /// The pinning failed (no I/O thread, a single CPU): stop trying.
  void give_up() {
    gave_up_ = true;
    pinned_ = false;
  }

  [[nodiscard]] bool pinned() const { return pinned_; }
  [[nodiscard]] bool due_check(clock::time_point now) const {
    return pinned_ && now >= next_check_;
  }

 private:
  bool pinned_ = false;
  bool gave_up_ = false;
  bool light_ = false;  // every window since light_since_ was light
  clock::time_point light_since_;
  clock::time_point backed_off_until_;
  clock::time_point next_check_;
};

/// The system part: puts the calling thread and the I/O threads of one ZeroMQ context (found by
/// the context's ZMQ_THREAD_NAME_PREFIX, "<prefix>/ZMQbg/IO/<n>") on the CPU the calling thread
/// runs on, and puts back the CPU sets they had. Linux only.
class ThreadColocation {
 public:
  explicit ThreadColocation(int zmq_thread_name_prefix) : prefix_(zmq_thread_name_prefix) {}
  ~ThreadColocation() { unpin(); }
  ThreadColocation(const ThreadColocation&) = delete;
  ThreadColocation& operator=(const ThreadColocation&) = delete;

  /// From the thread to pin: the CPU they now share, or -1 if there is nothing to gain (the
  /// thread may run on one CPU only already, or the context has no I/O thread yet).
  int pin();
  /// Their CPU sets as before pin() (from any thread; nothing if not pinned).
  void unpin();
  /// The calling thread's mean wait in the run queue per time it ran since the last call (us;
  /// /proc/thread-self/schedstat), or -1 where the kernel does not say.
  double mean_run_queue_wait_us();
  [[nodiscard]] bool pinned() const { return !saved_.empty(); }
  /// The CPU they share while pinned, else -1.
  [[nodiscard]] int cpu() const { return pinned() ? cpu_ : -1; }

  /// The thread ids of the context's I/O threads (for tests and pin()).
  [[nodiscard]] std::vector<pid_t> io_threads() const;

 private:
  struct Saved {
    pid_t tid;
    cpu_set_t cpus;
  };
  int prefix_;
  int cpu_ = -1;
  std::vector<Saved> saved_;
  std::uint64_t last_wait_ns_ = 0, last_runs_ = 0;
};

/// The two together, as the node's receiving thread uses them (off: does nothing).
class LightLoadColocation {
 public:
  LightLoadColocation(int zmq_thread_name_prefix, bool enabled)
      : threads_(zmq_thread_name_prefix), enabled_(enabled) {}
  /// Every load window, on the receiving thread.
  void update(double messages_per_s, ColocationPolicy::clock::time_point now);
  /// The threads' CPU sets as they were (the end of the node's run).
  void stop();
  /// The CPU the two share now, -1 while they are free (the node's status says it).
  [[nodiscard]] int cpu() const { return threads_.cpu(); }

 private:
  void act(ColocationPolicy::Action a);
  ThreadColocation threads_;
  ColocationPolicy policy_;
  bool enabled_;
  std::uint64_t pins_ = 0;
};

}  // namespace kinespec::node
