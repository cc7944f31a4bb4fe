#include "sender.hpp"

#include "stream/log.hpp"

namespace kinespec::bridge {

using steady = std::chrono::steady_clock;

namespace {
constexpr auto kDescriptionPeriod = std::chrono::seconds(1);
}

Sender::Sender(stream::Sink& sink, double status_interval_s,
               std::function<void(const BridgeCounters&)> status)
    : sink_(sink),
      interval_(std::chrono::duration_cast<steady::duration>(
          std::chrono::duration<double>(status_interval_s))),
      status_(std::move(status)),
      next_status_(steady::now() + interval_) {}

void Sender::send(BridgedSkeleton& p, std::span<const SegmentSample> segments,
                  std::uint64_t sequence, std::uint64_t capture_ns, std::uint64_t arrived_ns) {
  if (const auto r = p.stream.frame(segments, sequence, capture_ns, frame_); !r) {
    ++counters_.bad_frames;
    warn_once("bad frame " + p.stream.info().stream_id,
              "bridge: skeleton " + p.stream.info().stream_id + ": " + r.error());
    return;
  }
  const auto now = steady::now();
  if (!p.described || now - p.last_description >= kDescriptionPeriod) {
    env_.Clear();
    stream::to_wire(p.stream.info(), env_.mutable_description());
    env_.SerializeToString(&bytes_);
    (void)sink_.send(bytes_);
    p.described = true;
    p.last_description = now;
  }
  env_.Clear();
  stream::to_wire(frame_, env_.mutable_frame());
  env_.SerializeToString(&bytes_);
  if (sink_.send(bytes_))
    ++counters_.frames_sent;
  else
    ++counters_.not_sent;
  const std::uint64_t us = (stream::now_ns() - arrived_ns) / 1000;
  latency_.add(us);
  run_latency_.add(us);
}

void Sender::warn_once(const std::string& kind, const std::string& what) {
  if (warned_.emplace(kind, 0).second)
    stream::log(stream::LogLevel::warn, what + " (further ones are only counted)");
}

void Sender::report(bool force) {
  const auto now = steady::now();
  if (!force && now < next_status_) return;
  next_status_ = now + interval_;
  counters_.latency_p50_us = latency_.percentile(0.5);
  counters_.latency_p99_us = latency_.percentile(0.99);
  counters_.latency_max_us = std::uint32_t(latency_.max());
  counters_.run_latency_p50_us = run_latency_.percentile(0.5);
  counters_.run_latency_p99_us = run_latency_.percentile(0.99);
  counters_.run_latency_max_us = std::uint32_t(run_latency_.max());
  if (system_latency_.count()) {
    counters_.has_system_latency = true;
    counters_.system_latency_p50_us = system_latency_.percentile(0.5);
  }
  latency_.clear();
  system_latency_.clear();
  status_(counters_);
}

}  // namespace kinespec::bridge
