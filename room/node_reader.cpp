#include "node_reader.hpp"

#include <chrono>

#include "stream/curve.hpp"
#include "stream/transport.hpp"

namespace kinespec::room {

NodeReader::NodeReader(const DashboardConfig& cfg, DashboardCounters& counters)
    : counters_(counters) {
  for (const auto& o : cfg.osc) osc_.emplace_back(o, cfg.osc_hz);
  sub_.set(zmq::sockopt::subscribe, "f/");
  sub_.set(zmq::sockopt::subscribe, "status");
  sub_.set(zmq::sockopt::rcvhwm, 200000);
  sub_.set(zmq::sockopt::linger, 0);
  stream::make_curve_client(sub_, cfg.curve);
  stream::connect_socket(sub_, cfg.node);
}

NodeReader::~NodeReader() {
  stop_ = true;
  if (thread_.joinable()) thread_.join();
}

void NodeReader::start() {
  thread_ = std::thread([this] { run(); });
}

void NodeReader::take(Batch& out) {
  out.n_updates = out.n_statuses = 0;
  out.dropped = 0;
  std::lock_guard lock(mutex_);
  std::swap(out, pending_);
}

void NodeReader::run() {
  zmq::message_t topic, body;
  auto next_round = std::chrono::steady_clock::now();
  while (!stop_.load(std::memory_order_relaxed)) {
    // One round every kRound at most: the node publishes a round's updates one by one, and a
    // wake-up per update cost the dashboard twice the CPU of the 20 ms poll it replaces (50
    // performers x 120 Hz: 37% of a core, 18% before). OSC then leaves within kRound.
    std::this_thread::sleep_until(next_round);
    zmq::pollitem_t item{sub_.handle(), 0, ZMQ_POLLIN, 0};
    if (zmq::poll(&item, 1, std::chrono::milliseconds(100)) <= 0) continue;
    next_round = std::chrono::steady_clock::now() + kRound;
    // a round of at most 1024 messages, parsed straight into the batch (the dashboard's thread
    // only swaps batches under the lock)
    std::lock_guard lock(mutex_);
    Batch& b = pending_;
    for (int n = 0; n < 1024 && sub_.recv(topic, zmq::recv_flags::dontwait); ++n) {
      if (!topic.more() || !sub_.recv(body, zmq::recv_flags::none)) continue;
      const std::string_view tp(static_cast<const char*>(topic.data()), topic.size());
      if (tp == "status") {
        if (b.n_statuses == b.statuses.size()) b.statuses.emplace_back();
        if (b.statuses[b.n_statuses].ParseFromArray(body.data(), int(body.size()))) ++b.n_statuses;
        continue;
      }
      if (b.n_updates >= kMaxPending) {
        ++b.dropped;
        continue;
      }
      if (b.n_updates == b.updates.size()) b.updates.emplace_back();
      wire::FeatureUpdate& u = b.updates[b.n_updates];
      if (!u.ParseFromArray(body.data(), int(body.size()))) continue;
      ++b.n_updates;
      ++counters_.updates;
      const auto now = std::chrono::steady_clock::now();
      std::uint64_t sent = 0, errors = 0;
      for (auto& o : osc_) {
        o.send(u, now);
        sent += o.sent();
        errors += o.errors();
      }
      counters_.osc_sent = sent;
      counters_.osc_errors = errors;
    }
  }
}

}  // namespace kinespec::room
