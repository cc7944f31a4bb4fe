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

#include "dashboard_config.hpp"

namespace kinespec::room {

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
  /// What it follows (NodeReader::where).
  [[nodiscard]] const std::string& following() const noexcept;
  /// Serves until `stop` is true.
  void run(const std::atomic<bool>& stop);
  [[nodiscard]] const DashboardCounters& counters() const noexcept;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace kinespec::room
