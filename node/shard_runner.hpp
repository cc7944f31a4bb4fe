#pragma once
/// \file shard_runner.hpp
/// A Shard and the hand-over of its work between the node's receiving thread and a worker
/// thread of the shard's own.
///
/// The receiving thread stage()s every message for the shard as it receives it. Once per
/// receive round it then either
///  - hand_over()s the staged share to the worker thread, which runs it and leaves the output
///    for take_done(); or
///  - when the share is small and the worker idle, try_claim()s the shard (the worker then
///    waits), runs the share itself with run_staged() and release()s the shard.
/// A hand-over costs a context switch on each side, more than a small share's work; claiming
/// keeps one thread on it. Either way one thread at a time runs the shard, so a stream's
/// messages are handled, and its updates come out, in arrival order.
///
/// A runner that is never start()ed has no worker thread: the receiving thread's own shard,
/// which it runs with run_staged() every round.
///
/// Thread rules: stage(), hand_over(), try_claim(), run_staged(), release() and take_done() are
/// the receiving thread's; counters() and take_max_batch_us() any thread's.

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <mutex>
#include <string_view>
#include <thread>
#include <vector>

#include "counters.hpp"
#include "learn/performer.hpp"
#include "shard.hpp"

namespace kinespec::node {

/// How often idle streams are looked for (closed after ShardContext::stream_timeout_s).
inline constexpr std::chrono::milliseconds kIdleSweepPeriod{100};

class ShardRunner {
 public:
  ShardRunner(dsp::FeatureWeights weights, const ShardContext& context, ShardShared& shared,
              std::size_t index = 0);
  ~ShardRunner();  // stop()s the worker
  ShardRunner(const ShardRunner&) = delete;
  ShardRunner& operator=(const ShardRunner&) = delete;

  /// Starts the worker thread. It wakes the receiving thread through `wake_fd` (an eventfd) when
  /// it has output and that thread is asleep (`receiver_sleeping`).
  void start(int wake_fd, const std::atomic<bool>& receiver_sleeping);
  /// Ends the worker: it runs what it was handed, ends its streams ("shutdown") and exits.
  /// Their 'ended' messages wait for take_done(). Without a worker, nothing.
  void stop();

  /// Copies one received message into the staging buffer (the receive buffers are reused).
  void stage(std::string_view bytes, std::uint64_t receive_ns, std::uint64_t source);
  [[nodiscard]] std::size_t staged() const noexcept { return stage_.items.size(); }
  /// Gives the staged share to the worker thread (appended to what it has not started yet).
  void hand_over();
  /// Claims the shard if the worker is idle with nothing handed over and fewer than
  /// `max_messages` are staged; then moves the worker's earlier output onto `to` first (the
  /// streams' order) and returns true. The caller run_staged()s and release()s.
  bool try_claim(std::size_t max_messages, std::vector<Outgoing>& to, std::size_t& to_count);
  /// Runs the staged share on the calling thread with its analyzers; the output is in shard().
  void run_staged(learn::AnalyzerCache& with);
  /// After run_staged() on a claimed shard: publishes its counters and lets the worker go on.
  void release();
  /// Moves the worker's output onto `to`.
  void take_done(std::vector<Outgoing>& to, std::size_t& to_count);
  [[nodiscard]] bool has_done() const;

  /// The shard: for the thread that runs it (the receiving thread without a worker, or while it
  /// holds the claim).
  [[nodiscard]] Shard& shard() noexcept { return shard_; }
  /// The worker thread's analyzers (a runner without a worker: the receiving thread's).
  [[nodiscard]] learn::AnalyzerCache& analyzers() noexcept { return analyzers_; }
  /// Makes what the receiving thread's runs of the shard counted visible to counters().
  void publish_counters();
  [[nodiscard]] NodeCounters counters() const;
  /// The longest run of a handed-over share since the last call, in microseconds.
  double take_max_batch_us();

 private:
  struct Item {
    std::size_t offset, size;
    std::uint64_t receive_ns;
    std::uint64_t source;  // the sender (stream::UdpReceiver source_key), 0 for ZeroMQ
  };
  /// Messages as one byte buffer and their places in it; hand-overs swap whole inboxes.
  struct Inbox {
    std::vector<char> bytes;
    std::vector<Item> items;
    void add(std::string_view b, std::uint64_t t, std::uint64_t source);
    void append(const Inbox& other);
    void clear() noexcept;
  };
  void run(const Inbox& batch, learn::AnalyzerCache& with);
  void loop(int wake_fd, const std::atomic<bool>& receiver_sleeping);

  Shard shard_;
  learn::AnalyzerCache analyzers_;  // the FFT plans and buffers of its thread's pipelines
  Inbox stage_;              // the receiving thread's
  // guarded by m_:
  mutable std::mutex m_;
  std::condition_variable cv_;
  Inbox handed_;  // handed over, not started yet
  bool stop_ = false;
  std::vector<Outgoing> done_;  // slots reused; done_count_ in use
  std::size_t done_count_ = 0;
  NodeCounters snapshot_;
  double max_batch_us_ = 0;
  bool claimed_ = false;            // the receiving thread holds the shard: the worker waits
  bool running_ = false;            // the worker runs the shard
  bool waits_for_release_ = false;  // the worker sleeps until release(), which notifies it
  std::thread thread_;
};

}  // namespace kinespec::node
