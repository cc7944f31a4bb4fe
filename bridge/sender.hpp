#pragma once
/// \file sender.hpp
/// What every bridge does once its protocol is parsed: per skeleton a SkeletonStream whose
/// description goes to the node before its first frame and again every second, frames converted
/// and handed to the sink, and the counters and added latency its status line prints.

#include <atomic>
#include <chrono>
#include <cstdint>
#include <functional>
#include <map>
#include <span>
#include <string>

#include "skeleton_stream.hpp"
#include "stream/latency_histogram.hpp"
#include "stream/transport.hpp"

namespace kinespec::bridge {

/// How long a bridge waits before it tries a capture system again.
inline constexpr std::chrono::seconds kReconnectPeriod{1};

/// What a bridge did so far (its status line).
struct BridgeCounters {
  std::uint64_t connections = 0;   ///< sessions started
  std::uint64_t packets = 0;       ///< data packets read
  std::uint64_t frames_sent = 0;   ///< kinespec frames handed to the sink
  std::uint64_t not_sent = 0;      ///< refused by the sink
  std::uint64_t bad_packets = 0;   ///< data packets that do not parse (dropped)
  std::uint64_t bad_frames = 0;    ///< skeleton frames that do not convert (untracked, ...)
  std::uint64_t framing_lost = 0;  ///< connections dropped because the byte stream broke
  std::uint32_t skeletons = 0;     ///< in the current definitions
  /// Added latency of each frame: from its packet's bytes arriving to the frame handed to the
  /// sink, in us; over the last status interval, and over the whole run.
  std::uint32_t latency_p50_us = 0, latency_p99_us = 0, latency_max_us = 0;
  std::uint32_t run_latency_p50_us = 0, run_latency_p99_us = 0, run_latency_max_us = 0;
  /// The capture system's own latency (exposure to transmission) where its protocol says it
  /// (NatNet 3+), p50 over the last interval; has_system_latency false where it does not (QTM).
  bool has_system_latency = false;
  std::uint32_t system_latency_p50_us = 0;
};

/// A skeleton of the current session and whether the node has its description.
struct Performer {
  SkeletonStream stream;
  bool described = false;
  std::chrono::steady_clock::time_point last_description{};
};

/// Sends performers' frames to a sink and keeps the counters (one thread).
class Sender {
 public:
  Sender(stream::Sink& sink, double status_interval_s,
         std::function<void(const BridgeCounters&)> status);

  [[nodiscard]] BridgeCounters& counters() noexcept { return counters_; }
  /// Converts one skeleton's frame and sends it (its description first when due). A frame that
  /// does not convert is counted and its first problem logged. `arrived_ns`: when its packet's
  /// bytes were read (CLOCK_REALTIME), for the added latency.
  void send(Performer& p, std::span<const SegmentSample> segments, std::uint64_t sequence,
            std::uint64_t capture_ns, std::uint64_t arrived_ns);
  /// One frame's system latency as its protocol reports it.
  void system_latency(std::uint64_t us) { system_latency_.add(us); }
  /// Logs the first problem of each kind; the rest are only counted.
  void warn_once(const std::string& kind, const std::string& what);
  /// Calls the status callback when the interval has passed (or now, with `force`).
  void report(bool force = false);
  /// Waits kReconnectPeriod (or until `stop`), reporting meanwhile: between connection attempts.
  void pause(const std::atomic<bool>& stop);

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

/// A capture system's timestamps on this machine's clock: the offset between the two is taken
/// at the first frame of a session (reset() for the next one), so capture times keep the
/// system's own spacing.
class CaptureClock {
 public:
  void reset() noexcept { has_offset_ = false; }
  /// The local time (CLOCK_REALTIME ns) of a frame stamped `system_ns` that arrived at
  /// `arrived_ns`.
  [[nodiscard]] std::uint64_t local(std::int64_t system_ns, std::uint64_t arrived_ns) noexcept {
    if (!has_offset_) {
      offset_ns_ = std::int64_t(arrived_ns) - system_ns;
      has_offset_ = true;
    }
    return std::uint64_t(offset_ns_ + system_ns);
  }

 private:
  std::int64_t offset_ns_ = 0;
  bool has_offset_ = false;
};

/// A stream id from a prefix and a system's skeleton name: characters outside
/// [A-Za-z0-9_.:-] become '_', at most 64.
[[nodiscard]] std::string stream_id_of(const std::string& prefix, const std::string& name);
/// A random session id (a new connection, a restarted measurement).
[[nodiscard]] std::uint32_t random_session();

}  // namespace kinespec::bridge
