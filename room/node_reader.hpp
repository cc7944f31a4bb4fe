#pragma once
/// \file node_reader.hpp
/// The node's PUB (or every node's updates on a NATS server: --nats), followed on a thread of
/// its own: each update goes out over OSC the moment it
/// arrives (within kRound: 2 ms; thinned per stream to --osc-hz), and the updates and status
/// messages are handed to the dashboard's thread in batches (take(), every 20 ms: the page
/// redraws 10 times a second).

#include <atomic>
#include <chrono>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "dashboard_config.hpp"
#include "kinespec.pb.h"
#include "osc.hpp"
#include "stream/update_source.hpp"

namespace kinespec::room {

class NodeReader {
 public:
  /// What arrived since the last take(), in order of arrival per kind: updates[0, n_updates)
  /// and statuses[0, n_statuses). The messages past the counts are kept to be parsed into again
  /// (their buffers circulate between the two threads: no allocation per update).
  struct Batch {
    std::vector<wire::FeatureUpdate> updates;
    std::vector<wire::NodeStatus> statuses;
    std::size_t n_updates = 0, n_statuses = 0;
    std::uint64_t dropped = 0;  ///< updates not kept: the dashboard's thread fell behind
  };
  /// Connects to cfg.node (CURVE with cfg.curve), or to cfg.nats, and opens cfg.osc; reads once
  /// start()ed.
  /// Throws what the connection or an OSC destination throws, naming it.
  NodeReader(const DashboardConfig& cfg, DashboardCounters& counters);
  ~NodeReader();  ///< stops the thread
  NodeReader(const NodeReader&) = delete;
  NodeReader& operator=(const NodeReader&) = delete;
  void start();
  /// What it follows, as the log says it: the node's endpoint, or "nats " and the servers.
  [[nodiscard]] const std::string& where() const noexcept { return where_; }
  /// Everything since the last call, into `out` (whose messages are then reused).
  void take(Batch& out);

  /// Updates kept for take() at most: beyond that (a stalled dashboard thread, 3 s of 500
  /// performers at 120 Hz) newer ones are counted and dropped, OSC still gets them.
  static constexpr std::size_t kMaxPending = 200000;
  /// The reader reads at most once per this: what OSC waits at most for an update.
  static constexpr std::chrono::milliseconds kRound{2};

 private:
  void run();
  static stream::UpdateSourceOptions source_options(const DashboardConfig& cfg);
  /// One message into the batch (the lock held), and each update out over OSC.
  void handle(std::string_view topic, std::string_view body, Batch& b);
  stream::UpdateSource source_;  // the node's PUB, or --nats
  std::vector<OscOut> osc_;
  std::string where_;  // what source_ follows, as the log says it
  DashboardCounters& counters_;
  std::mutex mutex_;
  Batch pending_;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

}  // namespace kinespec::room
