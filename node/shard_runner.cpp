#include "shard_runner.hpp"

#include <unistd.h>

#include <algorithm>
#include <chrono>

namespace kinespec::node {

using namespace kinespec::stream;  // (the wire, its value types, files)
using namespace kinespec::learn;   // (the pipelines, the model)

using steady = std::chrono::steady_clock;

void ShardRunner::Inbox::add(std::string_view b, std::uint64_t t, std::uint64_t source) {
  items.push_back({bytes.size(), b.size(), t, source});
  bytes.insert(bytes.end(), b.begin(), b.end());
}

void ShardRunner::Inbox::append(const Inbox& other) {
  for (const Item& it : other.items)
    add(std::string_view(other.bytes.data() + it.offset, it.size), it.receive_ns, it.source);
}

void ShardRunner::Inbox::clear() noexcept {
  bytes.clear();
  items.clear();
}

ShardRunner::ShardRunner(dsp::FeatureWeights weights, const ShardContext& context,
                         ShardShared& shared, std::size_t index)
    : shard_(context, shared, index), analyzers_(weights) {}

ShardRunner::~ShardRunner() { stop(); }

void ShardRunner::start(int wake_fd, const std::atomic<bool>& receiver_sleeping) {
  {
    std::lock_guard lk(m_);
    stop_ = false;
  }
  thread_ = std::thread([this, wake_fd, &receiver_sleeping] { loop(wake_fd, receiver_sleeping); });
}

void ShardRunner::stop() {
  if (!thread_.joinable()) return;
  {
    std::lock_guard lk(m_);
    stop_ = true;
  }
  cv_.notify_one();
  thread_.join();
}

void ShardRunner::stage(std::string_view bytes, std::uint64_t receive_ns, std::uint64_t source) {
  stage_.add(bytes, receive_ns, source);
}

void ShardRunner::hand_over() {
  if (stage_.items.empty()) return;
  {
    std::lock_guard lk(m_);
    if (handed_.items.empty())
      std::swap(handed_, stage_);
    else
      handed_.append(stage_);
  }
  cv_.notify_one();
  stage_.clear();
}

bool ShardRunner::try_claim(std::size_t max_messages, std::vector<Outgoing>& to,
                            std::size_t& to_count) {
  std::lock_guard lk(m_);
  if (stage_.items.size() >= max_messages || !handed_.items.empty() || running_) return false;
  move_outgoing(done_, done_count_, to, to_count);
  claimed_ = true;
  return true;
}

void ShardRunner::run(const Inbox& batch, AnalyzerCache& with) {
  for (const Item& it : batch.items)
    shard_.ingest(std::string_view(batch.bytes.data() + it.offset, it.size), it.receive_ns, with,
                  it.source);
}

void ShardRunner::run_staged(AnalyzerCache& with) {
  run(stage_, with);
  stage_.clear();
}

void ShardRunner::release() {
  bool wake = false;
  {
    std::lock_guard lk(m_);
    snapshot_ = shard_.counters();
    claimed_ = false;
    wake = waits_for_release_;  // (a notification otherwise would wake it for nothing)
  }
  if (wake) cv_.notify_one();
}

void ShardRunner::take_done(std::vector<Outgoing>& to, std::size_t& to_count) {
  std::lock_guard lk(m_);
  move_outgoing(done_, done_count_, to, to_count);
}

bool ShardRunner::has_done() const {
  std::lock_guard lk(m_);
  return done_count_ > 0;
}

void ShardRunner::publish_counters() {
  std::lock_guard lk(m_);
  snapshot_ = shard_.counters();
}

NodeCounters ShardRunner::counters() const {
  std::lock_guard lk(m_);
  return snapshot_;
}

double ShardRunner::take_max_batch_us() {
  std::lock_guard lk(m_);
  return std::exchange(max_batch_us_, 0.0);
}

/// The worker thread. Wakes the receiving thread (eventfd) only when that thread is asleep or
/// about to be: otherwise it collects the output on its next round anyway, and every wake-up
/// is a context switch, which is what costs most on a virtual machine.
void ShardRunner::loop(int wake_fd, const std::atomic<bool>& receiver_sleeping) {
  Inbox mine;
  auto next_sweep = steady::now() + kIdleSweepPeriod;
  while (true) {
    bool stopping = false;
    {
      std::unique_lock lk(m_);
      // Wait for work, the sweep, or the end, while the receiving thread does not hold the shard.
      while (claimed_ || !(stop_ || !handed_.items.empty() || steady::now() >= next_sweep)) {
        if (claimed_) {
          waits_for_release_ = true;
          cv_.wait(lk);
          waits_for_release_ = false;
        } else {
          cv_.wait_until(lk, next_sweep);
        }
      }
      std::swap(mine, handed_);
      stopping = stop_;
      running_ = true;
    }
    const auto t0 = steady::now();
    run(mine, analyzers_);
    mine.clear();
    const auto t1 = steady::now();
    if (t1 >= next_sweep) {
      shard_.close_idle_streams();
      next_sweep = t1 + kIdleSweepPeriod;
    }
    if (stopping) shard_.end_all("shutdown");
    bool any = false;
    {
      std::lock_guard lk(m_);
      any = shard_.out_count() > 0;
      running_ = false;
      shard_.take_out(done_, done_count_);
      snapshot_ = shard_.counters();
      max_batch_us_ =
          std::max(max_batch_us_, std::chrono::duration<double, std::micro>(t1 - t0).count());
    }
    if (any && receiver_sleeping.load()) {
      const std::uint64_t one = 1;
      (void)!::write(wake_fd, &one, sizeof one);
    }
    if (stopping) return;
  }
}

}  // namespace kinespec::node
