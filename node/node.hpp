#pragma once
/// \file node.hpp
/// The live node, wiring its pieces together: its inputs (inputs.hpp: UDP, with signed datagrams
/// through signed_input.hpp, ZeroMQ SUB and PULL, and the NATS partitions it leases), the shards
/// of its streams (shard.hpp: one learn::PerformerPipeline per stream) and their threads
/// (shard_runner.hpp), its model and the one before (model_switch.hpp), the control socket and
/// teaching (control.hpp), the recording (recorder.hpp), and the outputs its updates and status
/// go to (a ZeroMQ PUB socket, NATS subjects).
///
/// Threading: the node's own thread (run()) owns every socket: it receives, stages each message
/// for the shard that owns its stream (streams are spread over --threads shards by a hash of
/// their id), runs shard 0, and publishes what all shards produce. Shard i > 0 has a worker
/// thread that runs its share of a receive round when the share is big (spill_messages); a
/// small share, while the worker is idle, the node's thread runs itself (ShardRunner: the claim).
/// A shard is run by one thread at a time, so a stream's messages are handled, and its updates
/// published, in arrival order. With threads = 1 the node's thread
/// does all. At light load a round waits out a latency budget (--max-delay-us) so frames are
/// taken, analysed and published in batches, not one wake-up each. A slow subscriber cannot slow
/// ingest: the PUB socket never blocks; past its high-water mark (--pub-hwm messages queued for
/// that subscriber) ZeroMQ drops further messages to that subscriber only.

#include <array>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "colocation.hpp"
#include "control.hpp"
#include "inputs.hpp"
#include "learn/model.hpp"
#include "learn/performer.hpp"
#include "model_switch.hpp"
#include "recorder.hpp"
#include "shard.hpp"
#include "shard_runner.hpp"
#include "stream/curve.hpp"
#include "stream/latency_histogram.hpp"
#include "stream/nats.hpp"
#include "stream/transport.hpp"
#include "stream/wire.hpp"

namespace kinespec::node {

/// Pending updates that are handed to ZeroMQ at once (NodeConfig::coalesce_us).
inline constexpr std::size_t kCoalesceMaxUpdates = 64;

/// Whether the node hands its `pending` updates to ZeroMQ now: when the inputs are idle (poll
/// found nothing), when kCoalesceMaxUpdates are pending, when coalescing is off
/// (coalesce_us <= 0), or when the oldest has waited coalesce_us.
[[nodiscard]] inline bool coalesced_flush_due(std::size_t pending, bool inputs_idle,
                                              std::chrono::steady_clock::duration oldest_waited,
                                              double coalesce_us) noexcept {
  return pending > 0 && (inputs_idle || pending >= kCoalesceMaxUpdates || coalesce_us <= 0 ||
                         oldest_waited >= std::chrono::duration<double, std::micro>(coalesce_us));
}

/// Heavy load: more messages a second than this (over the last 10 ms).
inline constexpr double kBusyMessagesPerSecond = 20000;

/// How long the receiving thread sleeps after a round that took messages, arriving at
/// `messages_per_s`, before it looks again (NodeConfig::max_delay_us): the whole budget at light
/// load; none under heavy load, where a batch gathers while the round before it is analysed
/// and waiting would only add latency (500 performers at 120 Hz: p50 0.43 -> 0.56-0.86 ms with
/// a wait for 16 messages, for no CPU measurably saved).
[[nodiscard]] inline std::chrono::steady_clock::duration gather_time(
    double max_delay_us, double messages_per_s) noexcept {
  if (messages_per_s > kBusyMessagesPerSecond || !(max_delay_us > 0)) return {};
  return std::chrono::duration_cast<std::chrono::steady_clock::duration>(
      std::chrono::duration<double, std::micro>(max_delay_us));
}

struct NodeConfig {
  std::vector<std::string> udp;       ///< HOST:PORT to bind
  std::vector<std::string> zmq_sub;   ///< endpoints to connect a SUB to (all topics)
  std::vector<std::string> zmq_pull;  ///< endpoints to bind a PULL to
  std::string pub = "tcp://127.0.0.1:45455";
  learn::PipelineSettings pipeline;
  double stream_timeout_s = 5.0;   ///< a stream silent this long is closed
  std::size_t max_streams = 1024;  ///< more concurrent streams are refused
  int pub_hwm = 10000;             ///< messages queued per subscriber before ZeroMQ drops
  int udp_buffer_bytes = stream::UdpReceiver::kDefaultReceiveBufferBytes;  ///< per UDP socket
  double status_interval_s = 1.0;
  /// Updates are handed to ZeroMQ in batches (coalesced_flush_due): when 64 are pending, the
  /// inputs are idle, or the oldest has waited this long (0 = each at once). Batching wakes
  /// ZeroMQ's I/O thread once per batch instead of once per update, which under load costs less CPU
  /// than it adds latency.
  double coalesce_us = 200;
  /// Latency budget of a round at light load (0 = a round per wake-up, as it comes): after a
  /// round that took messages, the receiving thread sleeps until this long after that round
  /// began before it looks again (gather_time()), so what arrives meanwhile is received,
  /// analysed and published as one batch. The first message after a quiet spell is taken at
  /// once. A light node then wakes once per max_delay_us instead of once or twice a frame
  /// (each wake-up costs system calls here and in ZeroMQ's I/O thread, which sends to the
  /// subscribers: far more than a frame's analysis), for at most this much more latency.
  double max_delay_us = 2000;
  /// Updates published per stream and second at most (0 = every update, the default): a
  /// stream's update is published when it is at least rate / publish_hz frames after its last
  /// published one (on average: 100 Hz at 30 publishes every 3rd or 4th), or its label differs
  /// from the last published one's; the others are analysed and labelled, not sent. A
  /// published update carries the newest values; a subscriber that draws at 30 Hz reads a
  /// quarter of the messages of a 120 Hz stream, and the node sends a quarter.
  double publish_hz = 0;
  /// Threads that share the streams (spread by stream id): the receiving thread runs one share,
  /// threads - 1 workers the others. 1 = everything on the receiving thread.
  int threads = 2;
  /// A worker runs its shard's share of a receive round on its own thread from this many
  /// messages on (a backlog, a burst); a smaller share, while the worker is idle, the receiving
  /// thread runs itself, since a hand-over costs a context switch on each side.
  std::size_t spill_messages = 16;
  /// If set, every message the node takes in that is an Envelope is recorded to this .kspec
  /// file exactly as received (kinespec record's format), written once per receive round.
  std::string record_path;
  /// If set, a key file (stream::DatagramKeys): UDP datagrams must be signed with one of its keys;
  /// the rest are dropped as `unauthenticated`. ZeroMQ inputs are not affected (CURVE).
  std::string udp_key_file;
  /// If set, the node's CURVE secret key (kinespec keygen --curve): the PUB output and the PULL
  /// inputs are CURVE servers and take only clients whose public key is in curve_allow.
  std::string curve_key_file;
  std::vector<std::string> curve_allow;  ///< allow-list files of client public keys
  /// If set, the endpoint of a ZeroMQ REP socket the node binds to take commands (load a
  /// model, show it, roll back: docs/control.md); with curve_key_file it is a CURVE server
  /// like the others. Every stream's pipeline then computes every embedding part, so a model
  /// reading any of them can be switched to without the windows starting again.
  std::string control;
  /// If set (with `control`), a session folder for live teaching (teaching.hpp): through the
  /// control socket, examples are marked on the live streams and a model trained from them.
  std::string teach_dir;
  /// If set, NATS server URL(s) (nats://HOST:PORT[,...]; docs/nats.md): frames are also taken
  /// from the partition subjects this node owns, and updates and status are published there
  /// (kinespec.f.<stream>, kinespec.status.<node_name>). `pub` may then be empty (no ZeroMQ).
  std::string nats;
  stream::nats::Credentials nats_credentials;  ///< how the node proves who it is to the servers
  std::string node_name;          ///< unique among the nodes of a NATS (default: host-pid)
  unsigned nats_partitions = 16;  ///< of the server's mapping (docs/nats/*.conf)
  /// Partitions taken without leases (a static split); empty: leased (nats::PartitionLeases).
  std::vector<unsigned> nats_own;
  double lease_ttl_s = 2.0;  ///< a dead node's partitions are taken by the others after this
  int lease_replicas = 1;    ///< of the lease bucket when this node creates it (3 in a cluster)
  /// At light load (under 10000 messages a second for a second), the receiving thread and
  /// ZeroMQ's I/O thread run on one CPU, the one the receiving thread is on, until the load
  /// rises over 20000 a second or another program waits for that CPU (colocation.hpp): on two
  /// CPUs a round's wake-up of the I/O thread on the other one costs more than its work.
  bool colocate = true;
};

class Node {
 public:
  /// Binds / connects every socket. Throws std::runtime_error naming the endpoint, or if the
  /// model's settings differ from config.pipeline.
  Node(NodeConfig config, learn::Model model);
  ~Node();
  Node(const Node&) = delete;
  Node& operator=(const Node&) = delete;

  /// Serves until `stop` is true, then publishes an 'ended' update for every open stream and a
  /// last status, and returns (within about 100 ms + the ZeroMQ linger of 500 ms).
  void run(const std::atomic<bool>& stop);

  /// Switches every stream to `model`: its filters, windows and sequence go on, its label
  /// smoothing starts again, and its updates carry the new model's id from its next frame on.
  /// The model before it is kept for roll_back_model(). Returns the new model's id. Throws
  /// std::runtime_error saying why a model is refused (settings other than the node's, or a
  /// part the streams do not compute). The receiving thread's (the control socket), or before
  /// run().
  std::string use_model(learn::Model model) { return models_.use(std::move(model)); }
  /// Back to the model before the last use_model (which is then the one to roll back to).
  /// Throws std::runtime_error if there is none.
  std::string roll_back_model() { return models_.roll_back(); }
  [[nodiscard]] std::shared_ptr<const learn::Model> model() const { return models_.current(); }

  /// Where the sockets actually are (ports chosen by the system for port 0); "" without PUB.
  [[nodiscard]] std::string pub_endpoint() const { return pub_endpoint_; }
  /// n of its ZeroMQ I/O threads' names, "<n>/ZMQbg/IO/<i>" (ThreadColocation::io_threads()).
  [[nodiscard]] int zmq_thread_name_prefix() const { return zmq_thread_prefix_; }
  [[nodiscard]] std::string control_endpoint() const { return control_endpoint_; }
  [[nodiscard]] std::vector<std::string> udp_endpoints() const { return inputs_->udp_endpoints(); }
  [[nodiscard]] std::vector<std::string> pull_endpoints() const {
    return inputs_->pull_endpoints();
  }
  /// The recording (--record), nullptr without one: what it recorded, and what it lost to a
  /// failing file system. Any thread.
  [[nodiscard]] const Recorder* recorder() const noexcept { return recorder_.get(); }
  /// ZeroMQ clients the CURVE allow-list refused (0 without --curve-key).
  [[nodiscard]] std::uint64_t clients_refused() const noexcept {
    return zap_ ? zap_->refused() : 0;
  }
  /// The counters so far (summed over the workers; safe to call while run() runs).
  [[nodiscard]] NodeCounters counters() const;

  /// The work run() does for one received message (an Envelope's bytes, received at
  /// receive_ns), done on the calling thread by the shard that owns the stream: for benchmarks,
  /// and only while run() is not running. flush_pending() hands the updates to ZeroMQ.
  void ingest(std::string_view bytes, std::uint64_t receive_ns, std::uint64_t source = 0);
  void flush_pending();

 private:
  // the constructor's steps: the CURVE key pair (none without --curve-key; the ZAP allow-list
  // set up), the PUB and NATS outputs, the control socket, the inputs
  stream::CurveKeyPair load_curve();
  void open_outputs(const stream::CurveKeyPair& curve);
  void open_nats();
  void open_control(const stream::CurveKeyPair& curve);
  /// Binds a socket that clients reach: a CURVE server on the allow-list with --curve-key,
  /// else warned about when it is not on loopback. Returns the endpoint bound.
  std::string bind_server(zmq::socket_t& s, const std::string& endpoint,
                          const stream::CurveKeyPair& curve, const std::string& name,
                          const std::string& anyone_who_reaches_it);

  /// Every message an input takes: recorded, offered to teaching, staged for its shard.
  void take(std::string_view bytes, std::uint64_t receive_ns, std::uint64_t source);
  [[nodiscard]] std::size_t shard_of(std::string_view stream_id) const noexcept {
    return shard_of_stream(stream_id, shards_.size());
  }
  /// One round of run(): waits up to `wait` ms for an input, the control socket (item
  /// `control_item`) or a worker's output (`wake_item`), then the steps below. Whether anything
  /// was ready.
  bool round(stream::Poller& poller, int wait, std::size_t wake_item, std::size_t control_item);
  // The steps of a round, in order (all on the receiving thread):
  /// Drains the inputs that are ready (a bounded batch each), staging each message for its
  /// shard; then this round's records and teaching frames are written (one write each).
  void receive_round(const stream::Poller& poller);
  /// Hands each worker its staged share, or claims the shard (claimed_ids_) to run the share
  /// here when it is small and the worker idle. Returns how many were claimed.
  std::size_t hand_out_shares();
  /// Runs shard 0 and the claimed shares on this thread, then releases the claimed workers.
  void run_shares_here(std::size_t claimed);
  /// Idle-stream sweep, counters, the output of the workers, load estimate, coalesced flush,
  /// status.
  void end_of_round(std::chrono::steady_clock::time_point round_start, bool idle);
  /// The poll timeout of the next round's wait (ms).
  [[nodiscard]] int wait_ms() const;
  /// run()'s end: every stream ended, the last updates and status out, the recording synced.
  void finish();
  [[nodiscard]] std::chrono::steady_clock::duration status_period() const;

  void collect();  // moves what the workers produced into pending_
  /// Appends the shard's output to pending_.
  void queue(Shard& shard);
  /// Starts the coalescing clock if pending_ was empty (`before`) and is not now.
  void started_pending(std::size_t before);
  /// Shard 0: the receiving thread's own, run by it every round (its runner has no worker).
  [[nodiscard]] ShardRunner& receivers_shard() noexcept { return *shards_[0]; }
  void publish_status();
  void send_message(const std::string& topic, const std::string& body);
  void start_workers();
  void stop_workers();
  [[nodiscard]] bool workers_have_output() const;

  /// Messages a second over the last 10 ms, against the heavy-load threshold.
  struct LoadEstimate {
    std::uint64_t window_start_count = 0;
    std::chrono::steady_clock::time_point window_start;
    bool busy = false;
    double messages_per_s = 0;  // over the last full window
    /// True when a window closed (messages_per_s is new).
    bool update(std::uint64_t received_now, std::chrono::steady_clock::time_point now);
  };
  /// run()'s state between rounds.
  struct LoopState {
    std::uint64_t received = 0;
    LoadEstimate load;
    std::chrono::steady_clock::time_point next_status, next_sweep;
    /// NodeConfig::max_delay_us: the last round took messages; the next begins at gather_until.
    bool gathering = false;
    std::chrono::steady_clock::time_point gather_until;
  };
  LoopState loop_;

  NodeConfig config_;
  ModelSwitch models_;          // the model the shards label with, and the one before
  ShardContext shard_context_;  // read by every shard; outlives them (shards_ come after)
  ShardShared shared_;
  /// One per shard; shard 0 is the receiving thread's, 1.. have worker threads while run() runs.
  std::vector<std::unique_ptr<ShardRunner>> shards_;
  std::vector<std::size_t> claimed_ids_;  // the shards this thread claimed in a round
  zmq::context_t ctx_;
  int zmq_thread_prefix_;                      // ctx_'s I/O threads' names: apart from other nodes'
  LightLoadColocation colocation_;             // --colocate: finds ctx_'s I/O thread by that name
  std::unique_ptr<stream::ZapAllowList> zap_;  // --curve-key: the allow-list (before any bind)
  std::vector<std::unique_ptr<stream::MessageOutput>> outputs_;  // ZeroMQ PUB, NATS
  int wake_fd_ = -1;                   // eventfd: a worker or a control job has news
  std::atomic<bool> sleeping_{false};  // the node's thread is in (or entering) poll
  // --nats: the connection, its input and output, the leases (destroyed in reverse order)
  std::unique_ptr<stream::nats::Connection> nats_;  // driven by run()'s loop
  std::unique_ptr<stream::nats::FrameInput> nats_in_;
  std::unique_ptr<stream::nats::Connection> nats_leases_;  // the lease thread's
  std::unique_ptr<stream::nats::PartitionLeases> leases_;
  std::unique_ptr<ControlServer> control_;  // --control (with --teach: the teaching session)
  std::string control_endpoint_;
  std::unique_ptr<InputSet> inputs_;    // NATS, ZeroMQ PULL and SUB, UDP
  std::unique_ptr<Recorder> recorder_;  // --record
  std::string pub_endpoint_;
  std::atomic<std::uint64_t> updates_out_{0};
  wire::NodeStatus status_;
  std::string out_;
  stream::LatencyHistogram latencies_us_;  // receive -> publish of the updates since the status
  double max_round_us_ = 0;                // longest receive round since the last status
  std::vector<Outgoing> pending_;          // slots reused; pending_count_ in use
  std::size_t pending_count_ = 0;
  std::chrono::steady_clock::time_point pending_since_;
};

}  // namespace kinespec::node
