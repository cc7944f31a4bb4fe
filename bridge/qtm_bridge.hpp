#pragma once
/// \file qtm_bridge.hpp
/// `kinespec bridge qtm`: a QTM RT client that turns every skeleton QTM streams into a kinespec
/// stream sent to a node (UDP or ZeroMQ, through a stream::Sink). It connects, asks for protocol
/// version 1.25, reads the frame rate (GetParameters General) and the skeleton definitions
/// (GetParameters Skeleton:global), and streams `StreamFrames AllFrames Skeleton:global` over
/// the TCP connection: world coordinates. `Skeleton` without the suffix is in local coordinates
/// (each segment relative to its parent); from a QTM that refuses `:global` the bridge streams
/// those and composes world positions (SkeletonStream::set_local). On the shared bridge loop
/// (bridge_loop.hpp): frame numbers that go back are a new session in place. Each connection is a
/// new session of every stream; when QTM goes away (closed, restarted, unreachable) the bridge
/// tries again every second. A skeleton with no tracked segments sends nothing, so the node ends
/// its stream after its timeout; one that (re)appears starts again (its description first).

#include <atomic>
#include <cstdint>
#include <functional>
#include <string>

#include "qtm.hpp"
#include "sender.hpp"
#include "stream/transport.hpp"

namespace kinespec::bridge {

struct QtmBridgeConfig {
  std::string host = "127.0.0.1";
  std::uint16_t port = qtm::kDefaultPort;
  std::string id_prefix;     ///< stream id = prefix + skeleton name (invalid characters -> '_')
  double body_height_m = 0;  ///< 0: estimated per skeleton from its first frame
  double status_interval_s = 1;
};

/// Runs until `stop`. `status` is called every status_interval_s with the counters (latency
/// percentiles over the last interval) and once at the end. Messages about connections and
/// malformed input go to the kinespec log.
void run_qtm_bridge(const QtmBridgeConfig& config, stream::Sink& sink,
                    const std::atomic<bool>& stop,
                    const std::function<void(const BridgeCounters&)>& status);

}  // namespace kinespec::bridge
