#pragma once
/// \file node.hpp
/// The live node: ingest over UDP (Boost.Asio sockets) and ZeroMQ (SUB connects, PULL binds),
/// one PerformerPipeline per stream, feature updates and a status message published over a
/// ZeroMQ PUB socket.
///
/// Threading: one thread runs everything (run()). Sockets, stream states and the analyzers are
/// owned by that thread; nothing is shared. A slow subscriber cannot slow ingest: the PUB
/// socket never blocks; past its high-water mark (--pub-hwm messages queued for that
/// subscriber) ZeroMQ drops further messages to that subscriber only.

#include <array>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

#include "latency_histogram.hpp"
#include "model.hpp"
#include "performer.hpp"
#include "transport.hpp"
#include "wire.hpp"

namespace kinespec::stream {

struct NodeConfig {
  std::vector<std::string> udp;       ///< HOST:PORT to bind
  std::vector<std::string> zmq_sub;   ///< endpoints to connect a SUB to (all topics)
  std::vector<std::string> zmq_pull;  ///< endpoints to bind a PULL to
  std::string pub = "tcp://127.0.0.1:45455";
  PipelineSettings pipeline;
  double stream_timeout_s = 5.0;   ///< a stream silent this long is closed
  std::size_t max_streams = 1024;  ///< more concurrent streams are refused
  int pub_hwm = 10000;             ///< messages queued per subscriber before ZeroMQ drops
  double status_interval_s = 1.0;
  /// Updates are handed to ZeroMQ in batches: when 64 are pending or the oldest has waited this
  /// long (0 = each at once). Batching wakes ZeroMQ's I/O thread once per batch instead of once
  /// per update, which under load costs less CPU than it adds latency.
  double coalesce_us = 200;
};

/// Counters, readable after run() returns (and published in NodeStatus).
struct NodeCounters {
  std::uint64_t frames_in = 0;
  std::uint64_t updates_out = 0;
  std::uint64_t streams_refused = 0;
  std::uint64_t streams_closed = 0;
  std::uint64_t window_restarts = 0;
  std::array<std::uint64_t, kDropReasons> drops{};
};

class Node {
 public:
  /// Binds / connects every socket. Throws std::runtime_error naming the endpoint, or if the
  /// model's settings differ from config.pipeline.
  Node(NodeConfig config, Model model);
  ~Node();
  Node(const Node&) = delete;
  Node& operator=(const Node&) = delete;

  /// Serves until `stop` is true, then publishes an 'ended' update for every open stream and a
  /// last status, and returns (within about 100 ms + the ZeroMQ linger of 500 ms).
  void run(const std::atomic<bool>& stop);

  /// Where the sockets actually are (ports chosen by the system for port 0).
  [[nodiscard]] std::string pub_endpoint() const { return pub_endpoint_; }
  [[nodiscard]] std::vector<std::string> udp_endpoints() const;
  [[nodiscard]] std::vector<std::string> pull_endpoints() const { return pull_endpoints_; }
  [[nodiscard]] const NodeCounters& counters() const { return counters_; }

  /// What run() does with every message it receives (an Envelope's bytes, received at
  /// receive_ns): public so that benchmarks can measure the work per message without sockets.
  /// Updates it produces are handed to ZeroMQ by the next flush (run() does that).
  void ingest(std::string_view bytes, std::uint64_t receive_ns);
  /// Hands pending updates to ZeroMQ.
  void flush_pending();

 private:
  struct StreamState;
  using Streams = std::unordered_map<std::string, std::unique_ptr<StreamState>>;
  void on_description(const wire::StreamDescription& d, std::string_view bytes);
  void on_frame(const wire::SkeletonFrame& f, std::uint64_t receive_ns);
  void publish_update(StreamState& s, const PipelineOutput& out, const wire::SkeletonFrame& f,
                      std::uint64_t receive_ns);
  void publish_ended(StreamState& s, const std::string& reason);
  void publish_status();
  void send_message(const std::string& topic, const std::string& body);
  void close_idle_streams();
  void remember_description(StreamState& s, std::string_view bytes);
  void erase_stream(Streams::iterator it);
  void drop(DropReason r, const std::string& stream_id);

  NodeConfig config_;
  Model model_;
  dsp::NearestCentroid classifier_;
  AnalyzerCache analyzers_;
  zmq::context_t ctx_;
  std::unique_ptr<zmq::socket_t> pub_;
  std::vector<std::unique_ptr<zmq::socket_t>> inputs_;
  std::vector<std::unique_ptr<UdpReceiver>> udp_;
  std::string pub_endpoint_;
  std::vector<std::string> pull_endpoints_;
  Streams streams_;
  /// Each stream's description bytes (the key views StreamState::description_bytes) -> stream.
  std::unordered_map<std::string_view, StreamState*> by_description_;
  NodeCounters counters_;
  std::array<bool, kDropReasons> warned_{};
  wire::Envelope env_;
  wire::FeatureUpdate update_;
  wire::NodeStatus status_;
  wire::PipelineSettings settings_msg_;
  std::string out_;
  std::vector<double> distances_;
  LatencyHistogram latencies_us_;  // receive -> publish of the updates since the last status
  double max_round_us_ = 0;        // longest processing round since the last status
  struct Pending {
    std::string topic, body;
    std::uint64_t receive_ns = 0;
  };
  std::vector<Pending> pending_;  // slots reused; pending_count_ in use
  std::size_t pending_count_ = 0;
  std::chrono::steady_clock::time_point pending_since_;
};

}  // namespace kinespec::stream
