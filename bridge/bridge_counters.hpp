#pragma once
/// \file bridge_counters.hpp
/// What a bridge did so far: the counters and latencies of its status line.

#include <cstdint>

namespace kinespec::bridge {

/// What a bridge did so far (its status line).
struct BridgeCounters {
  std::uint64_t connections = 0;   ///< sessions started
  std::uint64_t packets = 0;       ///< data packets read
  std::uint64_t frames_sent = 0;   ///< kinespec frames handed to the sink
  std::uint64_t not_sent = 0;      ///< refused by the sink
  std::uint64_t bad_packets = 0;   ///< data packets that do not parse (dropped)
  std::uint64_t bad_frames = 0;    ///< skeleton frames that do not convert (untracked, ...)
  std::uint64_t out_of_order = 0;  ///< frames late or twice (dropped: FrameOrder)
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

}  // namespace kinespec::bridge
