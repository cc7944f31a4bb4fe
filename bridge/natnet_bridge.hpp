#pragma once
/// \file natnet_bridge.hpp
/// `kinespec bridge natnet`: a NatNet 3.x client (OptiTrack Motive 2.x) that turns every
/// skeleton Motive streams into a kinespec stream sent to a node. It sends NAT_CONNECT to the
/// server's command port until it answers with its server info (NatNet version 3.x required),
/// asks for the data descriptions (the skeletons: bone names, ids, parents), and takes the
/// frames: from the multicast group on the data port, or with --unicast on the data port and
/// the command socket (Motive sends unicast frames to the client). It runs on the shared bridge
/// loop (bridge_loop.hpp): each connection is a new session of every stream, and frame numbers
/// that go back a new session in place; a server silent for 3 s or a skeleton id the
/// descriptions do not have makes the bridge connect again (and read the descriptions again).

#include <atomic>
#include <cstdint>
#include <functional>
#include <string>

#include "natnet.hpp"
#include "sender.hpp"
#include "stream/transport.hpp"

namespace kinespec::bridge {

struct NatNetBridgeConfig {
  std::string server = "127.0.0.1";
  std::uint16_t command_port = natnet::kCommandPort;
  std::uint16_t data_port = natnet::kDataPort;
  std::string multicast = natnet::kMulticastGroup;  ///< empty: unicast
  /// This machine's IPv4 address to bind the sockets on (and join the group on); empty: the
  /// interface that routes to the server.
  std::string bind;
  std::string id_prefix;     ///< stream id = prefix + skeleton name
  double body_height_m = 0;  ///< 0: estimated per skeleton from its first frame
  double rate_hz = 120;      ///< NatNet 3 does not say its frame rate: Motive's camera rate
  double status_interval_s = 1;
};

void run_natnet_bridge(const NatNetBridgeConfig& config, stream::Sink& sink,
                       const std::atomic<bool>& stop,
                       const std::function<void(const BridgeCounters&)>& status);

}  // namespace kinespec::bridge
