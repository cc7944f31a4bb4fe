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
  out.updates.clear();
  out.statuses.clear();
  out.dropped = 0;
  std::lock_guard lock(mutex_);
  std::swap(out, pending_);
}

void NodeReader::run() {
  zmq::message_t topic, body;
  std::vector<wire::FeatureUpdate> got;
  std::vector<wire::NodeStatus> statuses;
  while (!stop_.load(std::memory_order_relaxed)) {
    zmq::pollitem_t item{sub_.handle(), 0, ZMQ_POLLIN, 0};
    if (zmq::poll(&item, 1, std::chrono::milliseconds(100)) <= 0) continue;
    // a round of at most 1024 messages, handed over under one lock
    for (int n = 0; n < 1024 && sub_.recv(topic, zmq::recv_flags::dontwait); ++n) {
      if (!topic.more() || !sub_.recv(body, zmq::recv_flags::none)) continue;
      const std::string_view tp(static_cast<const char*>(topic.data()), topic.size());
      if (tp == "status") {
        if (statuses.emplace_back().ParseFromArray(body.data(), int(body.size()))) continue;
        statuses.pop_back();
        continue;
      }
      wire::FeatureUpdate& u = got.emplace_back();
      if (!u.ParseFromArray(body.data(), int(body.size()))) {
        got.pop_back();
        continue;
      }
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
    std::lock_guard lock(mutex_);
    for (auto& s : statuses) pending_.statuses.push_back(std::move(s));
    for (auto& u : got) {
      if (pending_.updates.size() < kMaxPending)
        pending_.updates.push_back(std::move(u));
      else
        ++pending_.dropped;
    }
    got.clear();
    statuses.clear();
  }
}

}  // namespace kinespec::room
