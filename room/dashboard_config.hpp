#pragma once
/// \file dashboard_config.hpp
/// What a dashboard is told (DashboardConfig) and what it counts (DashboardCounters), apart from
/// the dashboard itself so that its rooms (node_reader, shared_state) read them without
/// including the room above them.

#include <atomic>
#include <cstdint>
#include <string>
#include <vector>

#include "stream/curve.hpp"
#include "stream/nats.hpp"

namespace kinespec::room {

struct DashboardConfig {
  std::string node = "tcp://127.0.0.1:45455";  ///< the node's PUB endpoint
  std::string nats;  ///< or a NATS server's URL(s): every node's updates (docs/nats.md)
  stream::nats::Credentials nats_credentials;  ///< how it proves who it is to the servers
  std::string http = "127.0.0.1:8080";  ///< HOST:PORT to serve on; "" = no HTTP
  std::string assets;                   ///< folder with index.html, app.js, vendor/
  std::string model;                    ///< model file: category centroids in (q1, qc)
  /// The node's --control endpoint ("" = none): pages that hold the teaching token then teach
  /// (examples, train, roll back; teach_gate.hpp), and the plane shows the centroids of the
  /// model the node labels with.
  std::string control;
  /// The teaching token pages must offer (TeachGate::kTokenChars of hex); "" = a new one each
  /// start. Only with `control`.
  std::string teach_token;
  /// Pages beyond this machine may teach too (with the token). Off: only pages whose connection
  /// comes from loopback may, whatever address `http` binds.
  bool remote_teach = false;
  std::vector<std::string> osc;  ///< OSC destinations HOST:PORT
  double osc_hz = 30;            ///< per stream; 0 = every update
  double history_s = 60;         ///< traces kept for the page
  stream::CurveClient curve;     ///< for a node run with --curve-key
  /// Origins (scheme://host[:port]) whose pages may open the live WebSocket besides the
  /// dashboard's own (http://ADDRESS:PORT, http://localhost:PORT for a loopback one).
  std::vector<std::string> allow_origins;
  std::size_t max_clients = 64;  ///< WebSocket clients at once; more get 503
};

/// Counters of a running dashboard (any thread).
struct DashboardCounters {
  std::atomic<std::uint64_t> updates{0}, osc_sent{0}, osc_errors{0}, ticks{0}, clients{0};
  /// WebSocket upgrades refused: a foreign Origin or Host (403), over max_clients (503), a
  /// wrong teaching token or the right one from beyond loopback without remote_teach (403).
  std::atomic<std::uint64_t> refused_origin{0}, refused_full{0}, refused_token{0};
  /// Teaching commands from pages that may not teach (answered to that page only, not passed on).
  std::atomic<std::uint64_t> refused_teach{0};
};

}  // namespace kinespec::room
