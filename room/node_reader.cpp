#include "node_reader.hpp"

#include <chrono>
#include <cstdio>

#include "stream/nats.hpp"

namespace kinespec::room {

NodeReader::NodeReader(const DashboardConfig& cfg, DashboardCounters& counters)
    : source_(source_options(cfg)),
      where_(cfg.nats.empty() ? cfg.node : "nats " + stream::nats::redacted(cfg.nats)),
      counters_(counters) {
  for (const auto& o : cfg.osc) osc_.emplace_back(o, cfg.osc_hz);
}

stream::UpdateSourceOptions NodeReader::source_options(const DashboardConfig& cfg) {
  stream::UpdateSourceOptions o;
  o.endpoint = cfg.node;
  o.curve = cfg.curve;
  o.rcvhwm = 200000;
  o.nats_url = cfg.nats;
  o.nats_credentials = cfg.nats_credentials;
  o.client_name = "kinespec dashboard";
  return o;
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
  auto next_round = std::chrono::steady_clock::now();
  std::string_view topic, body;
  bool heard = false;
  while (!stop_.load(std::memory_order_relaxed)) {
    // One round every kRound at most: the node publishes a round's updates one by one, and a
    // wake-up per update cost the dashboard twice the CPU of the 20 ms poll it replaces (50
    // performers x 120 Hz: 37% of a core, 18% before). OSC then leaves within kRound.
    std::this_thread::sleep_until(next_round);
    if (!source_.next(true, std::chrono::milliseconds(100), topic, body)) continue;
    if (!heard) {  // (scripts wait for this line instead of guessing how long connecting takes)
      std::fprintf(stderr, "kinespec dashboard: receiving from %s\n", where_.c_str());
      heard = true;
    }
    next_round = std::chrono::steady_clock::now() + kRound;
    // a round of at most 1024 messages, parsed straight into the batch (the dashboard's thread
    // only swaps batches under the lock)
    std::lock_guard lock(mutex_);
    handle(topic, body, pending_);
    for (int n = 1; n < 1024 && source_.next(false, {}, topic, body); ++n)
      handle(topic, body, pending_);
  }
}

void NodeReader::handle(std::string_view topic, std::string_view body, Batch& b) {
  if (topic == "status") {
    if (b.n_statuses == b.statuses.size()) b.statuses.emplace_back();
    if (b.statuses[b.n_statuses].ParseFromArray(body.data(), int(body.size()))) ++b.n_statuses;
    return;
  }
  if (b.n_updates >= kMaxPending) {
    ++b.dropped;
    return;
  }
  if (b.n_updates == b.updates.size()) b.updates.emplace_back();
  wire::FeatureUpdate& u = b.updates[b.n_updates];
  if (!u.ParseFromArray(body.data(), int(body.size()))) return;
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

}  // namespace kinespec::room
