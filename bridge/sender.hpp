#pragma once
/// \file sender.hpp
/// What every bridge does with a parsed frame: per skeleton a SkeletonStream whose description
/// goes to the node before its first frame and again every second, frames converted and handed
/// to the sink, and the counters and added latency its status line prints.

#include <chrono>
#include <cstdint>
#include <functional>
#include <map>
#include <span>
#include <string>

#include "bridge_counters.hpp"
#include "skeleton_stream.hpp"
#include "stream/latency_histogram.hpp"
#include "stream/transport.hpp"

namespace kinespec::bridge {

/// A skeleton of the current session and whether the node has its description.
struct BridgedSkeleton {
  SkeletonStream stream;
  bool described = false;
  bool refused = false;  ///< not sent (its stream id is another skeleton's, or too many)
  std::chrono::steady_clock::time_point last_description{};
};

/// Sends skeletons' frames to a sink and keeps the counters (one thread).
class Sender {
 public:
  Sender(stream::Sink& sink, double status_interval_s,
         std::function<void(const BridgeCounters&)> status);

  [[nodiscard]] BridgeCounters& counters() noexcept { return counters_; }
  /// Converts one skeleton's frame and sends it (its description first when due). A frame that
  /// does not convert is counted and its first problem logged. `arrived_ns`: when its packet's
  /// bytes were read (CLOCK_REALTIME), for the added latency.
  void send(BridgedSkeleton& p, std::span<const SegmentSample> segments, std::uint64_t sequence,
            std::uint64_t capture_ns, std::uint64_t arrived_ns);
  /// One frame's system latency as its protocol reports it.
  void system_latency(std::uint64_t us) { system_latency_.add(us); }
  /// Logs the first problem of each kind; the rest are only counted.
  void warn_once(const std::string& kind, const std::string& what);
  /// Calls the status callback when the interval has passed (or now, with `force`).
  void report(bool force = false);

 private:
  stream::Sink& sink_;
  std::chrono::steady_clock::duration interval_;
  std::function<void(const BridgeCounters&)> status_;
  std::chrono::steady_clock::time_point next_status_;
  BridgeCounters counters_;
  stream::LatencyHistogram latency_, run_latency_, system_latency_;
  std::map<std::string, int> warned_;
  wire::Envelope env_;
  std::string bytes_;
  stream::FrameData frame_;
};

}  // namespace kinespec::bridge
