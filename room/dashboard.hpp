#pragma once
/// \file dashboard.hpp
/// The rehearsal room's dashboard: a subscriber of a node (ZeroMQ SUB, like any client) that
/// serves a live browser dashboard (HTTP + WebSocket, Boost.Beast) and sends OSC to creative
/// tools. It costs the node nothing but one more subscriber. Threading: the node's PUB is read
/// on a thread of its own that sends OSC within 2 ms of an update (node_reader.hpp); everything
/// else runs on one Asio io_context: the updates taken from the reader every 20 ms, the browsers
/// given a snapshot 10 times a second (never one message per update). The browser protocol:
/// dashboard/protocol.md.

#include <atomic>
#include <memory>
#include <string>
#include <utility>  // (Boost 1.74 Asio, included after this, uses std::exchange without it)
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

class Dashboard {
 public:
  /// Binds the HTTP port, connects to the node, opens the OSC destinations, reads the assets
  /// and the model. Throws std::runtime_error / std::invalid_argument naming what is wrong.
  explicit Dashboard(DashboardConfig config);
  ~Dashboard();
  Dashboard(const Dashboard&) = delete;
  Dashboard& operator=(const Dashboard&) = delete;

  /// The HTTP endpoint actually bound (port 0 picks one), "" without HTTP.
  [[nodiscard]] std::string http_endpoint() const;
  /// The page's address for teaching (http://HOST:PORT/#teach=TOKEN), "" without teaching.
  [[nodiscard]] std::string teach_url() const;
  /// Serves until `stop` is true.
  void run(const std::atomic<bool>& stop);
  [[nodiscard]] const DashboardCounters& counters() const noexcept;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace kinespec::room
