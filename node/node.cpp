#include "node.hpp"

#include <sys/eventfd.h>
#include <sys/stat.h>
#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <limits>
#include <nlohmann/json.hpp>
#include <thread>
#include <zmq_addon.hpp>

#include "dsp/spectrum.hpp"
#include "stream/log.hpp"

namespace kinespec::node {

using namespace kinespec::stream;  // (the wire, its value types, files)
using namespace kinespec::learn;   // (the pipelines, the model)

using steady = std::chrono::steady_clock;

namespace {
constexpr auto kLoadWindow = std::chrono::milliseconds(10);
constexpr int kIdleWaitMs = 20;  // poll timeout with nothing pending
constexpr int kBusyWaitMs = 1;   // under heavy load, for a batch to gather
static_assert(ColocationPolicy::kHeavyMessagesPerSecond == kBusyMessagesPerSecond,
              "the threads are let go where rounds stop waiting for the budget");

/// Names the I/O threads of `ctx` (before its first socket) "<n>/ZMQbg/IO/<i>", n apart from the
/// other nodes' of this process, and returns n.
int name_zmq_threads(zmq::context_t& ctx) {
  static std::atomic<int> nodes{0};
  const int n = 1 + nodes.fetch_add(1) % 9999;
  if (zmq_ctx_set(ctx.handle(), ZMQ_THREAD_NAME_PREFIX, n) != 0)
    throw std::runtime_error("node: cannot name ZeroMQ's threads");
  return n;
}
}  // namespace

Node::Node(NodeConfig config, learn::Model model)
    : config_(std::move(config)),
      // a model that can change needs every part computed: all of them (PartMask's default)
      models_(model, config_.pipeline,
              config_.control.empty() ? model.needed_parts() : dsp::PartMask{}),
      ctx_(1),
      zmq_thread_prefix_(name_zmq_threads(ctx_)),
      colocation_(zmq_thread_prefix_, config_.colocate) {
  config_.pipeline.validate();
  if (config_.threads < 1 || config_.threads > 64)
    throw std::invalid_argument("threads must be 1..64, not " + std::to_string(config_.threads));
  if (const std::string m = models_.current()->mismatch(config_.pipeline); !m.empty())
    throw std::runtime_error(
        "the model was trained with other settings: " + m +
        " (retrain it with kinespec train, or run the node with the model's settings)");
  {
    // FFTW measures the first plan of a size for ~0.2 s; later plans of that size come from its
    // wisdom in ~0.1 ms. Measured here, before the sockets open: measured when a shard's first
    // performer arrives, it would hold every frame behind it for those 0.2 s. 2048 points serve
    // every window of up to 2048 samples (2 s up to 1024 Hz); longer windows plan on first use.
    const dsp::RealFft warm(dsp::zero_pad_length(0), true);
  }
  if (!(config_.publish_hz >= 0 && config_.publish_hz <= 10000))
    throw std::invalid_argument("publish_hz must be 0..10000, not " +
                                std::to_string(config_.publish_hz));
  if (!config_.teach_dir.empty() && config_.control.empty())
    throw std::runtime_error("--teach needs --control: the examples are marked through it");
  shard_context_.pipeline = config_.pipeline;
  shard_context_.stream_timeout_s = config_.stream_timeout_s;
  shard_context_.publish_hz = config_.publish_hz;
  shard_context_.max_streams = config_.max_streams;
  shard_context_.models = &models_.slot();
  shard_context_.parts = models_.computed();
  shard_context_.settings_msg = stream::to_wire(config_.pipeline);
  shard_context_.shards = std::size_t(config_.threads);
  for (int i = 0; i < config_.threads; ++i)
    shards_.push_back(std::make_unique<ShardRunner>(config_.pipeline.weights, shard_context_,
                                                    shared_, std::size_t(i)));
  wake_fd_ = ::eventfd(0, EFD_NONBLOCK | EFD_CLOEXEC);
  if (wake_fd_ < 0) throw std::runtime_error("node: cannot create an eventfd");

  route_protobuf_log();  // before any thread parses
  const CurveKeyPair curve = load_curve();
  open_outputs(curve);
  if (!config_.record_path.empty()) recorder_ = std::make_unique<Recorder>(config_.record_path);
  if (!config_.control.empty()) open_control(curve);
  InputOptions in;
  in.udp = config_.udp;
  in.zmq_pull = config_.zmq_pull;
  in.zmq_sub = config_.zmq_sub;
  in.udp_buffer_bytes = config_.udp_buffer_bytes;
  in.udp_key_file = config_.udp_key_file;
  inputs_ = std::make_unique<InputSet>(
      ctx_, in,
      [this](std::string_view bytes, std::uint64_t t, std::uint64_t source) {
        take(bytes, t, source);
      },
      [this, &curve](zmq::socket_t& s, const std::string& ep) {
        return bind_server(s, ep, curve, "the PULL", "can send frames");
      });
  if (nats_in_) inputs_->add(stream::nats::make_frame_input(*nats_, *nats_in_));
}

std::string Node::bind_server(zmq::socket_t& s, const std::string& endpoint,
                              const CurveKeyPair& curve, const std::string& name,
                              const std::string& anyone_who_reaches_it) {
  if (zap_) make_curve_server(s, curve);
  std::string bound = bind_socket(s, endpoint);
  if (zap_) zap_->watch(s, name + " " + bound);
  if (!zap_ && !is_local_endpoint(bound))
    log(LogLevel::warn, bound + " can be reached from other machines and has no --curve-key: "
                                "anyone who reaches it " + anyone_who_reaches_it);
  return bound;
}

CurveKeyPair Node::load_curve() {
  if (config_.curve_key_file.empty()) return {};
  if (config_.curve_allow.empty())
    throw std::runtime_error(
        "--curve-key needs --curve-allow FILE: the client public keys "
        "that may connect");
  if (!config_.zmq_sub.empty())
    throw std::runtime_error(
        "--zmq-sub cannot be combined with --curve-key (the node would be "
        "a CURVE client there); senders connect to --zmq-pull instead");
  CurveKeyPair curve = load_curve_secret(config_.curve_key_file);
  zap_ = std::make_unique<ZapAllowList>(ctx_, load_curve_allow(config_.curve_allow));
  return curve;
}

void Node::open_outputs(const CurveKeyPair& curve) {
  if (!config_.pub.empty()) {
    auto pub = std::make_unique<zmq::socket_t>(ctx_, zmq::socket_type::pub);
    pub->set(zmq::sockopt::sndhwm, config_.pub_hwm);
    pub->set(zmq::sockopt::linger, 500);
    pub_endpoint_ = bind_server(*pub, config_.pub, curve, "the PUB", "reads every performer");
    outputs_.push_back(make_zmq_pub_output(std::move(pub), pub_endpoint_));
  }
  if (!config_.nats.empty()) open_nats();
  if (outputs_.empty())
    throw std::runtime_error("the node has no output: give a PUB endpoint or a NATS URL");
}

void Node::open_control(const CurveKeyPair& curve) {
  zmq::socket_t socket(ctx_, zmq::socket_type::router);
  socket.set(zmq::sockopt::linger, 0);
  socket.set(zmq::sockopt::maxmsgsize, std::int64_t(kMaxControlMessageBytes));
  control_endpoint_ = bind_server(socket, config_.control, curve, "the control socket",
                                  "can change the node's model");
  // ipc://PATH: only this node's user may connect (a socket file's write permission is what a
  // local client needs); on tcp loopback without --curve-key every account of the machine may
  if (control_endpoint_.rfind("ipc://", 0) == 0) {
    const std::string path = control_endpoint_.substr(6);
    if (::chmod(path.c_str(), 0600) != 0)
      throw std::runtime_error("--control " + control_endpoint_ +
                               ": cannot make it this user's only: " + std::strerror(errno));
  }
  control_ = std::make_unique<ControlServer>(std::move(socket), models_, config_.pipeline,
                                             config_.teach_dir, wake_fd_);
}

Node::~Node() {
  stop_workers();  // before the eventfd they write to closes
  control_.reset();  // (a job under way writes to it too)
  if (wake_fd_ >= 0) ::close(wake_fd_);
}

NodeCounters Node::counters() const {
  NodeCounters c;
  for (const auto& r : shards_) c += r->counters();
  c.updates_out = updates_out_.load(std::memory_order_relaxed);
  const auto& signed_in = inputs_->signed_datagrams();
  c.drops[std::size_t(DropReason::unauthenticated)] += signed_in.unauthenticated();
  c.drops[std::size_t(DropReason::replayed)] += signed_in.replayed();
  if (nats_in_) c.drops[std::size_t(DropReason::wrong_partition)] += nats_in_->wrong_partition();
  return c;
}

void Node::ingest(std::string_view bytes, std::uint64_t receive_ns, std::uint64_t source) {
  ShardRunner& r = *shards_[shard_of(peek_envelope(bytes).stream_id)];
  r.shard().ingest(bytes, receive_ns, receivers_shard().analyzers(), source);
  queue(r.shard());
  r.publish_counters();
}

void Node::started_pending(std::size_t before) {
  if (before == 0 && pending_count_ > 0) pending_since_ = steady::now();
}

void Node::queue(Shard& shard) {
  const std::size_t before = pending_count_;
  shard.take_out(pending_, pending_count_);
  started_pending(before);
}

void Node::collect() {
  const std::size_t before = pending_count_;
  for (std::size_t i = 1; i < shards_.size(); ++i) shards_[i]->take_done(pending_, pending_count_);
  started_pending(before);
}

void Node::send_message(const std::string& topic, const std::string& body) {
  for (auto& o : outputs_) o->send(topic, body);
}

void Node::open_nats() {
  if (config_.node_name.empty()) {
    char host[256] = "node";
    (void)::gethostname(host, sizeof host - 1);
    config_.node_name = std::string(host) + "-" + std::to_string(::getpid());
  }
  if (!valid_stream_id(config_.node_name))
    throw std::runtime_error("node name '" + config_.node_name +
                             "' is not 1-64 of A-Z a-z 0-9 _ . : -");
  // frames and updates on a connection this node's thread drives (no thread hand-over a message);
  // the leases on one of their own (blocking requests, on the lease thread)
  const std::string client = "kinespec node " + config_.node_name;
  nats_ = std::make_unique<nats::Connection>(config_.nats, client, config_.nats_credentials,
                                             nats::Connection::Driven{wake_fd_});
  nats_in_ = std::make_unique<nats::FrameInput>(*nats_, config_.nats_partitions);
  outputs_.push_back(std::make_unique<nats::UpdatePublisher>(*nats_, config_.node_name));
  if (config_.nats_own.empty()) {
    nats::LeaseConfig lc;
    lc.node_name = config_.node_name;
    lc.ttl_s = config_.lease_ttl_s;
    lc.replicas = config_.lease_replicas;
    nats_leases_ =
        std::make_unique<nats::Connection>(config_.nats, client + " leases", config_.nats_credentials);
    leases_ = std::make_unique<nats::PartitionLeases>(*nats_leases_, *nats_in_, lc);
  } else {
    for (unsigned p : config_.nats_own) {
      if (p >= config_.nats_partitions)
        throw std::runtime_error("partition " + std::to_string(p) + " is not below " +
                                 std::to_string(config_.nats_partitions));
      nats_in_->own(p, std::numeric_limits<std::int64_t>::max());
    }
  }
  log(LogLevel::info, "node " + config_.node_name + ": frames from NATS " + nats_->urls() + " (" +
                          std::to_string(config_.nats_partitions) + " partitions, " +
                          (leases_ ? "leased" : "a static share") + ")");
}

void Node::flush_pending() {
  const std::uint64_t pub_ns = now_ns();
  for (std::size_t i = 0; i < pending_count_; ++i) {
    Outgoing& p = pending_[i];
    if (p.is_update) {
      append_publish_time(p.body, pub_ns);
      updates_out_.fetch_add(1, std::memory_order_relaxed);
      latencies_us_.add(pub_ns > p.receive_ns ? (pub_ns - p.receive_ns) / 1000 : 0);
    }
    send_message(p.topic, p.body);
  }
  pending_count_ = 0;
}

void Node::publish_status() {
  const NodeCounters c = counters();
  double max_round = max_round_us_;
  for (auto& r : shards_) max_round = std::max(max_round, r->take_max_batch_us());
  max_round_us_ = 0;
  StatusContent sc;
  sc.time_ns = now_ns();
  sc.frames_in = c.frames_in;
  sc.updates_out = c.updates_out;
  sc.drops = c.drops;
  sc.active_streams = std::uint32_t(shared_.active_streams.load(std::memory_order_relaxed));
  sc.streams_refused = c.streams_refused;
  sc.streams_closed = c.streams_closed;
  sc.max_round_us = max_round;
  sc.colocated_cpu = colocation_.cpu();
  sc.model = models_.current()->id;
  if (nats_in_) {
    sc.node = config_.node_name;
    for (unsigned p = 0; p < nats_in_->partitions(); ++p)
      if (nats_in_->owns(p)) sc.partitions.push_back(p);
    sc.fenced = nats_in_->fenced();
  }
  if (models_.previous()) sc.previous_model = models_.previous()->id;
  if (recorder_) sc.recording = recorder_->status();
  if (latencies_us_.count()) {
    sc.has_latency = true;
    sc.latency_p50_us = latencies_us_.percentile(0.50);
    sc.latency_p90_us = latencies_us_.percentile(0.90);
    sc.latency_p99_us = latencies_us_.percentile(0.99);
    sc.latency_max_us = double(latencies_us_.max());
    latencies_us_.clear();
  }
  encode_status(sc, status_, out_);
  static const std::string topic = "status";
  send_message(topic, out_);
}

void Node::start_workers() {
  for (std::size_t i = 1; i < shards_.size(); ++i) shards_[i]->start(wake_fd_, sleeping_);
}

void Node::stop_workers() {
  for (std::size_t i = 1; i < shards_.size(); ++i) shards_[i]->stop();
}

bool Node::workers_have_output() const {
  for (std::size_t i = 1; i < shards_.size(); ++i)
    if (shards_[i]->has_done()) return true;
  return false;
}

void Node::take(std::string_view bytes, std::uint64_t receive_ns, std::uint64_t source) {
  ++loop_.received;
  // The envelope read once on its way: what the recording and teaching keep, and where it is
  // routed (the shard parses it, once)
  const EnvelopePeek peek = peek_envelope(bytes);
  if (recorder_) {
    if (peek.is_envelope())
      recorder_->add(receive_ns, bytes);
    else
      recorder_->not_an_envelope();
  }
  if (control_ && control_->teaching())
    control_->teaching()->offer(bytes, receive_ns, peek.stream_id, peek.description);
  shards_[shard_of(peek.stream_id)]->stage(bytes, receive_ns, source);
}

void Node::receive_round(const Poller& poller) {
  inputs_->receive(poller);
  if (recorder_) recorder_->flush();  // this round's records: one write()
  if (control_ && control_->teaching()) control_->teaching()->flush();
}

std::size_t Node::hand_out_shares() {
  // A worker is woken only for a big share (a backlog, a burst): a small one, while the worker
  // is idle, this thread claims and runs itself after its own shard, since a hand-over is a
  // context switch on each side and costs more than the work.
  std::size_t claimed = 0;
  const std::size_t before = pending_count_;
  for (std::size_t i = 1; i < shards_.size(); ++i) {
    ShardRunner& r = *shards_[i];
    if (!r.staged()) continue;
    if (r.try_claim(config_.spill_messages, pending_, pending_count_))
      claimed_ids_[claimed++] = i;
    else
      r.hand_over();
  }
  started_pending(before);
  return claimed;
}

void Node::run_shares_here(std::size_t claimed) {
  // (with this thread's analyzers: one set warm in the cache, not one per shard)
  ShardRunner& own = receivers_shard();
  own.run_staged(own.analyzers());
  queue(own.shard());
  for (std::size_t k = 0; k < claimed; ++k) {
    ShardRunner& r = *shards_[claimed_ids_[k]];
    r.run_staged(own.analyzers());
    queue(r.shard());
    r.release();
  }
}

bool Node::LoadEstimate::update(std::uint64_t received_now, steady::time_point now) {
  if (now - window_start < kLoadWindow) return false;
  messages_per_s = double(received_now - window_start_count) /
                   std::chrono::duration<double>(now - window_start).count();
  busy = messages_per_s > kBusyMessagesPerSecond;
  window_start_count = received_now;
  window_start = now;
  return true;
}

void Node::end_of_round(steady::time_point round_start, bool idle) {
  ShardRunner& own = receivers_shard();
  const auto now = steady::now();
  if (now >= loop_.next_sweep) {
    own.shard().close_idle_streams();
    queue(own.shard());
    loop_.next_sweep = now + kIdleSweepPeriod;
  }
  own.publish_counters();
  collect();
  max_round_us_ =
      std::max(max_round_us_, std::chrono::duration<double, std::micro>(now - round_start).count());
  if (loop_.load.update(loop_.received, now)) colocation_.update(loop_.load.messages_per_s, now);
  if (coalesced_flush_due(pending_count_, idle, now - pending_since_, config_.coalesce_us))
    flush_pending();
  if (now >= loop_.next_status) {
    publish_status();
    loop_.next_status += status_period();
    if (loop_.next_status < now) loop_.next_status = now;
  }
}

steady::duration Node::status_period() const {
  return std::chrono::duration_cast<steady::duration>(
      std::chrono::duration<double>(config_.status_interval_s));
}

int Node::wait_ms() const {
  // Nothing pending: sleep until something arrives. A gathered batch: take it. Else (0 us
  // budget) light load: flush as soon as the inputs are idle (poll 0); heavy load: wait up to
  // 1 ms for more, so a batch gathers.
  if (loop_.gathering || workers_have_output()) return 0;
  if (pending_count_) return loop_.load.busy ? kBusyWaitMs : 0;
  return kIdleWaitMs;
}

bool Node::round(stream::Poller& poller, int wait, std::size_t wake_item,
                 std::size_t control_item) {
  // --max-delay-us: the next batch gathers while this thread sleeps (no wake-up a message).
  if (loop_.gathering) std::this_thread::sleep_until(loop_.gather_until);
  sleeping_.store(true);  // from here on a worker with output wakes this thread
  for (std::size_t i = 0; i < inputs_->size(); ++i)
    poller.set_item(i, inputs_->poll_item(i));  // (a NATS socket changes)
  const bool idle = !poller.wait(wait);
  sleeping_.store(false, std::memory_order_relaxed);
  const auto round_start = steady::now();
  if (poller.readable(wake_item)) {
    std::uint64_t n;
    (void)!::read(wake_fd_, &n, sizeof n);
  }
  const std::uint64_t received_before = loop_.received;
  receive_round(poller);
  if (control_) {
    if (poller.readable(control_item)) control_->serve();
    control_->finish_jobs();
  }
  run_shares_here(hand_out_shares());
  const auto gather = gather_time(config_.max_delay_us, loop_.load.messages_per_s);
  loop_.gathering = gather.count() > 0 && loop_.received > received_before;
  loop_.gather_until = round_start + gather;
  end_of_round(round_start, idle || loop_.gathering);  // a gathered batch is published whole
  inputs_->end_round();                                // (NATS: what the round published)
  return !idle;
}

void Node::run(const std::atomic<bool>& stop) {
  // polled: the inputs, the control socket, the eventfd of the workers and the control's jobs
  if (nats_) nats_->set_loop_thread();
  std::vector<zmq::pollitem_t> items;
  for (std::size_t i = 0; i < inputs_->size(); ++i) items.push_back(inputs_->poll_item(i));
  const std::size_t control_item = items.size();
  if (control_) items.push_back({control_->socket().handle(), 0, ZMQ_POLLIN, 0});
  const std::size_t wake_item = items.size();
  items.push_back({nullptr, wake_fd_, ZMQ_POLLIN, 0});
  Poller poller(std::move(items));
  start_workers();
  claimed_ids_.assign(shards_.size(), 0);
  loop_.next_status = steady::now() + status_period();
  loop_.next_sweep = steady::now() + kIdleSweepPeriod;
  loop_.load.window_start = steady::now();
  while (!stop.load(std::memory_order_relaxed)) round(poller, wait_ms(), wake_item, control_item);
  // stopped: what has already arrived is analysed before the streams end (stream::kDrainMax)
  const auto drain_end = steady::now() + stream::kDrainMax;
  while (steady::now() < drain_end &&
         round(poller, int(stream::kDrainQuiet.count()), wake_item, control_item)) {
  }
  finish();
}

void Node::finish() {
  colocation_.stop();
  ShardRunner& own = receivers_shard();
  stop_workers();  // each ends its streams ('ended' after their last updates)
  own.shard().end_all("shutdown");
  queue(own.shard());
  own.publish_counters();
  collect();
  flush_pending();
  publish_status();
  if (nats_) nats_->drain_writes(std::chrono::milliseconds(500));
  if (recorder_) recorder_->finish();
}

}  // namespace kinespec::node
