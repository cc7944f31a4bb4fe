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
#include "json_text.hpp"
#include "log.hpp"
#include "text.hpp"

namespace kinespec::stream {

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

Node::Node(NodeConfig config, Model model)
    : config_(std::move(config)),
      models_(std::make_shared<const Model>(std::move(model))),
      ctx_(1),
      zmq_thread_prefix_(name_zmq_threads(ctx_)),
      colocation_(zmq_thread_prefix_, config_.colocate) {
  config_.pipeline.validate();
  if (config_.threads < 1 || config_.threads > 64)
    throw std::invalid_argument("threads must be 1..64, not " + std::to_string(config_.threads));
  if (const std::string m = models_.get()->mismatch(config_.pipeline); !m.empty())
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
  const auto& pl = config_.pipeline;
  shard_context_.pipeline = pl;
  shard_context_.stream_timeout_s = config_.stream_timeout_s;
  if (!(config_.publish_hz >= 0 && config_.publish_hz <= 10000))
    throw std::invalid_argument("publish_hz must be 0..10000, not " +
                                std::to_string(config_.publish_hz));
  shard_context_.publish_hz = config_.publish_hz;
  shard_context_.max_streams = config_.max_streams;
  shard_context_.models = &models_;
  // a model that can change needs every part computed: all of them (PartMask's default)
  if (config_.control.empty()) shard_context_.parts = models_.get()->needed_parts();
  shard_context_.settings_msg =
      encode_settings({dsp::to_string(pl.filter), pl.order, pl.cutoff_hz, pl.ripple_db, pl.window_s,
                       pl.hop_frames, pl.weights.k1, pl.weights.k2});
  for (int i = 0; i < config_.threads; ++i)
    shards_.push_back(
        std::make_unique<ShardRunner>(config_.pipeline.weights, shard_context_, shared_));
  wake_fd_ = ::eventfd(0, EFD_NONBLOCK | EFD_CLOEXEC);
  if (wake_fd_ < 0) throw std::runtime_error("node: cannot create an eventfd");

  route_protobuf_log();  // before any thread parses
  const CurveKeyPair curve = load_curve();
  open_outputs(curve);
  if (!config_.record_path.empty())
    recorder_ = std::make_unique<RecordingWriter>(config_.record_path);
  if (!config_.teach_dir.empty()) {
    if (config_.control.empty())
      throw std::runtime_error("--teach needs --control: the examples are marked through it");
    teaching_ = std::make_unique<TeachingSession>(config_.teach_dir);
    log(LogLevel::info, "node: teaching session " + teaching_->recording_path());
  }
  if (!config_.control.empty()) open_control(curve);
  open_zmq_inputs(curve);
  open_udp_inputs();
}

void Node::warn_if_open(const std::string& where, const std::string& what) {
  if (!is_local_endpoint(where))
    log(LogLevel::warn, where + " can be reached from other machines and " + what);
}

std::string Node::bind_server(zmq::socket_t& s, const std::string& endpoint,
                              const CurveKeyPair& curve, const std::string& name,
                              const std::string& anyone_who_reaches_it) {
  if (zap_) make_curve_server(s, curve);
  std::string bound = bind_socket(s, endpoint);
  if (zap_)
    zap_->watch(s, name + " " + bound);
  else
    warn_if_open(bound, "has no --curve-key: anyone who reaches it " + anyone_who_reaches_it);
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
  control_ = std::make_unique<zmq::socket_t>(ctx_, zmq::socket_type::router);
  control_->set(zmq::sockopt::linger, 0);
  control_->set(zmq::sockopt::maxmsgsize, std::int64_t(kMaxControlMessageBytes));
  control_endpoint_ = bind_server(*control_, config_.control, curve, "the control socket",
                                  "can change the node's model");
  // ipc://PATH: only this node's user may connect (a socket file's write permission is what a
  // local client needs); on tcp loopback without --curve-key every account of the machine may
  if (control_endpoint_.rfind("ipc://", 0) == 0) {
    const std::string path = control_endpoint_.substr(6);
    if (::chmod(path.c_str(), 0600) != 0)
      throw std::runtime_error("--control " + control_endpoint_ +
                               ": cannot make it this user's only: " + std::strerror(errno));
  }
}

void Node::open_zmq_inputs(const CurveKeyPair& curve) {
  for (const auto& ep : config_.zmq_pull) {
    auto s = std::make_unique<zmq::socket_t>(ctx_, zmq::socket_type::pull);
    // per connected peer: PUSH waits when it is reached (nothing is lost), and it bounds what a
    // peer can make the node hold to 10000 x kMaxMessageBytes
    s->set(zmq::sockopt::rcvhwm, 10000);
    // a peer sending bigger messages is disconnected by ZeroMQ before they are buffered: without
    // the limit they are buffered whole (a PUSH peer's 300 MiB messages: 730 MiB of node)
    s->set(zmq::sockopt::maxmsgsize, std::int64_t(kMaxMessageBytes));
    s->set(zmq::sockopt::linger, 0);
    pull_endpoints_.push_back(bind_server(*s, ep, curve, "the PULL", "can send frames"));
    add_input(make_zmq_input(std::move(s), "zmq pull " + pull_endpoints_.back()));
  }
  for (const auto& ep : config_.zmq_sub) {
    auto s = std::make_unique<zmq::socket_t>(ctx_, zmq::socket_type::sub);
    s->set(zmq::sockopt::rcvhwm, 100000);
    s->set(zmq::sockopt::maxmsgsize, std::int64_t(kMaxMessageBytes));
    s->set(zmq::sockopt::linger, 0);
    s->set(zmq::sockopt::subscribe, "");
    connect_socket(*s, ep);
    add_input(make_zmq_input(std::move(s), "zmq sub " + ep));
  }
}

void Node::open_udp_inputs() {
  if (!config_.udp_key_file.empty()) {
    udp_keys_ = DatagramKeys::load(config_.udp_key_file);  // (refuses a key others can read)
  }
  for (const auto& ep : config_.udp) {
    auto input =
        std::make_unique<UdpInput>(std::make_unique<UdpReceiver>(ep, config_.udp_buffer_bytes));
    UdpReceiver& r = input->receiver();
    udp_.push_back(&r);
    // (a datagram is checked with --udp-key before it is taken)
    add_input(std::move(input), [this, &r](std::string_view d, std::uint64_t t, std::uint64_t src) {
      take_datagram(r, d, t, src);
    });
    if (udp_keys_.empty())
      warn_if_open(ep, "has no --udp-key: anyone who reaches it can send frames");
    // Without privilege the kernel sets at most net.core.rmem_max.
    const int got = r.receive_buffer_bytes();
    if (got < config_.udp_buffer_bytes)
      log(LogLevel::warn, r.describe() + ": receive buffer of " + std::to_string(got >> 20) +
                              " MiB, not the " + std::to_string(config_.udp_buffer_bytes >> 20) +
                              " MiB asked: a stall of the node loses datagrams sooner (raise "
                              "net.core.rmem_max, or run with CAP_NET_ADMIN)");
  }
}

Node::~Node() {
  stop_workers();  // before the eventfd they write to closes
  if (wake_fd_ >= 0) ::close(wake_fd_);
}

std::vector<std::string> Node::udp_endpoints() const {
  std::vector<std::string> v;
  for (const auto& u : udp_) v.push_back(u->describe());
  return v;
}

NodeCounters Node::counters() const {
  NodeCounters c;
  for (const auto& r : shards_) c += r->counters();
  c.updates_out = updates_out_.load(std::memory_order_relaxed);
  c.drops[std::size_t(DropReason::unauthenticated)] +=
      unauthenticated_.load(std::memory_order_relaxed);
  c.drops[std::size_t(DropReason::replayed)] += replayed_.load(std::memory_order_relaxed);
  if (nats_in_) c.drops[std::size_t(DropReason::wrong_partition)] += nats_in_->wrong_partition();
  return c;
}

std::size_t Node::shard_of(std::string_view bytes) const {
  if (shards_.size() == 1) return 0;
  return shard_of_stream(peek_stream_id(bytes), shards_.size());
}

void Node::ingest(std::string_view bytes, std::uint64_t receive_ns, std::uint64_t source) {
  ShardRunner& r = *shards_[shard_of(bytes)];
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
  add_input(nats::make_frame_input(*nats_, *nats_in_));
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
  const auto current = models_.get();
  sc.model = current->id;
  if (nats_in_) {
    sc.node = config_.node_name;
    for (unsigned p = 0; p < nats_in_->partitions(); ++p)
      if (nats_in_->owns(p)) sc.partitions.push_back(p);
    sc.fenced = nats_in_->fenced();
  }
  if (previous_) sc.previous_model = previous_->id;
  if (recorder_)
    sc.recording = RecordingContent{config_.record_path,
                                    record_error_,
                                    record_failed_,
                                    recorder_->records(),
                                    recorder_->bytes_written(),
                                    lost_records_.load(std::memory_order_relaxed),
                                    lost_bytes_.load(std::memory_order_relaxed)};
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
  if (recorder_) {
    if (record_check_.ParseFromArray(bytes.data(), int(bytes.size())) &&
        (record_check_.has_frame() || record_check_.has_description())) {
      if (record_failed_ && steady::now() < record_retry_) {  // not recorded: counted
        lost_records_.fetch_add(1, std::memory_order_relaxed);
        lost_bytes_.fetch_add(bytes.size(), std::memory_order_relaxed);
      } else {
        recorder_->add(receive_ns, bytes);
      }
    } else {
      not_recorded_.fetch_add(1, std::memory_order_relaxed);
    }
  }
  if (teaching_) teaching_->offer(bytes, receive_ns);
  shards_[shard_of(bytes)]->stage(bytes, receive_ns, source);
}

void Node::take_datagram(UdpReceiver& from, std::string_view datagram, std::uint64_t receive_ns,
                         std::uint64_t source) {
  if (udp_keys_.empty()) return take(datagram, receive_ns, source);
  if (const auto s = udp_keys_.open(datagram)) {
    if (replay_.take(*s, receive_ns)) return take(s->envelope, receive_ns, source);
    replayed_.fetch_add(1, std::memory_order_relaxed);
    constexpr auto r = std::size_t(DropReason::replayed);
    if (!shared_.warned[r].exchange(true, std::memory_order_relaxed))
      log(LogLevel::warn, from.describe() + ": dropping a signed datagram of key " +
                              udp_keys_.name(s->key) +
                              " that came before or is not fresh (a replay, or a sender whose "
                              "clock is more than 5 s off); further ones are only counted");
    return;
  }
  unauthenticated_.fetch_add(1, std::memory_order_relaxed);
  constexpr auto r = std::size_t(DropReason::unauthenticated);
  if (!shared_.warned[r].exchange(true, std::memory_order_relaxed))
    log(LogLevel::warn,
        from.describe() + ": dropping datagrams that are not signed with a key of " +
            config_.udp_key_file + "; further drops are only counted (see the status topic)");
}

void Node::add_input(std::unique_ptr<MessageInput> input, MessageInput::Take take) {
  if (!take)
    take = [this](std::string_view bytes, std::uint64_t receive_ns, std::uint64_t source) {
      this->take(bytes, receive_ns, source);
    };
  inputs_.push_back({std::move(input), std::move(take)});
}

void Node::receive_round(const Poller& poller) {
  // Each input takes at most a bounded batch a round, so none starves the others.
  for (std::size_t i = 0; i < inputs_.size(); ++i)
    if (const short ready = poller.revents(i)) inputs_[i].input->receive(ready, inputs_[i].take);
  flush_recording();  // this round's records: one write()
  if (teaching_) teaching_->flush();
}

void Node::flush_recording() noexcept {
  if (!recorder_) return;
  const std::uint64_t before = recorder_->records();
  try {
    recorder_->flush();
    recorded_.store(recorder_->records(), std::memory_order_relaxed);
    if (record_failed_ && recorder_->records() > before) {
      record_failed_ = false;
      log(LogLevel::warn, "recording " + config_.record_path +
                              " resumed; not recorded: " + std::to_string(lost_records_.load()) +
                              " messages, " + std::to_string(lost_bytes_.load()) + " bytes");
    }
  } catch (const std::exception& e) {
    // A full disk stops the recording, never the analysis: what could not be written is
    // counted, and writing is tried again every kRecordRetry.
    const auto [records, bytes] = recorder_->discard();
    lost_records_.fetch_add(records, std::memory_order_relaxed);
    lost_bytes_.fetch_add(bytes, std::memory_order_relaxed);
    record_retry_ = steady::now() + kRecordRetry;
    record_error_ = e.what();
    if (!record_failed_)
      log(LogLevel::error, std::string("recording ") + e.what() +
                               "; the analysis goes on, the recording is tried again every " +
                               std::to_string(kRecordRetry.count()) +
                               " s (what is not "
                               "recorded meanwhile is counted)");
    record_failed_ = true;
  }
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

void Node::run(const std::atomic<bool>& stop) {
  // polled: the inputs, the control socket, the workers' eventfd
  if (nats_) nats_->set_loop_thread();
  std::vector<zmq::pollitem_t> items;
  for (auto& in : inputs_) items.push_back(in.input->poll_item());
  const std::size_t control_item = items.size();
  if (control_) items.push_back({control_->handle(), 0, ZMQ_POLLIN, 0});
  const std::size_t wake_item = items.size();
  items.push_back({nullptr, wake_fd_, ZMQ_POLLIN, 0});
  Poller poller(std::move(items));
  start_workers();
  claimed_ids_.assign(shards_.size(), 0);
  loop_.next_status = steady::now() + status_period();
  loop_.next_sweep = steady::now() + kIdleSweepPeriod;
  loop_.load.window_start = steady::now();
  while (!stop.load(std::memory_order_relaxed)) {
    // --max-delay-us: the next batch gathers while this thread sleeps (no wake-up a message).
    if (loop_.gathering) std::this_thread::sleep_until(loop_.gather_until);
    // Nothing pending: sleep until something arrives. A gathered batch: take it. Else (0 us
    // budget) light load: flush as soon as the inputs are idle (poll 0); heavy load: wait up
    // to 1 ms for more, so a batch gathers.
    int wait_ms = kIdleWaitMs;
    if (loop_.gathering)
      wait_ms = 0;
    else if (pending_count_)
      wait_ms = loop_.load.busy ? kBusyWaitMs : 0;
    sleeping_.store(true);  // from here on a worker with output wakes this thread
    if (workers_have_output()) wait_ms = 0;
    for (std::size_t i = 0; i < inputs_.size(); ++i)
      poller.set_item(i, inputs_[i].input->poll_item());  // (a NATS socket changes)
    const bool idle = !poller.wait(wait_ms);
    sleeping_.store(false, std::memory_order_relaxed);
    const auto round_start = steady::now();
    if (poller.readable(wake_item)) {
      std::uint64_t n;
      (void)!::read(wake_fd_, &n, sizeof n);
    }
    const std::uint64_t received_before = loop_.received;
    receive_round(poller);
    if (control_ && poller.readable(control_item)) serve_control();
    if (training_.valid()) finish_training();
    if (loading_.valid()) finish_loading();
    run_shares_here(hand_out_shares());
    const auto gather = gather_time(config_.max_delay_us, loop_.load.messages_per_s);
    loop_.gathering = gather.count() > 0 && loop_.received > received_before;
    loop_.gather_until = round_start + gather;
    end_of_round(round_start, idle || loop_.gathering);  // a gathered batch is published whole
    for (auto& in : inputs_) in.input->end_round();      // (NATS: what the round published)
  }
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
  if (training_.valid()) training_.wait();  // (its answer goes nowhere: the socket closes)
  if (loading_.valid()) loading_.wait();
  if (recorder_) {
    record_retry_ = steady::now();  // a last try
    flush_recording();
    recorder_->sync();
  }
}

std::string Node::use_model(Model model) {
  if (const std::string m = model.mismatch(config_.pipeline); !m.empty())
    throw std::runtime_error("the model was trained with other settings than the node's: " + m);
  const dsp::PartMask need = model.needed_parts();
  for (std::size_t p = 0; p < dsp::kEmbeddingParts; ++p)
    if (need.on[p] && !shard_context_.parts.on[p])
      throw std::runtime_error(
          "the model reads the embedding part " +
          std::string(dsp::to_string(dsp::EmbeddingPart(p))) +
          ", which this node's streams do not compute (a node with --control computes all)");
  auto next = std::make_shared<const Model>(std::move(model));
  const std::string id = next->id;
  previous_ = models_.get();
  models_.put(std::move(next));
  log(LogLevel::info, "node: labelling with model " + id + " (before: " + previous_->id + ")");
  return id;
}

std::string Node::roll_back_model() {
  if (!previous_) throw std::runtime_error("there is no model to roll back to");
  return use_model(*previous_);
}

namespace {
nlohmann::json describe_model(const Model& m) {
  nlohmann::json centroids = nlohmann::json::array();
  for (std::size_t i = 0; i < m.categories() && i < m.feature_centroids.size(); ++i)
    centroids.push_back({{"name", m.classifier.names[i]},
                         {"q1", m.feature_centroids[i][0]},
                         {"qc", m.feature_centroids[i][1]}});
  return {{"id", m.id},
          {"categories", m.classifier.names},
          {"centroids", centroids},
          {"embedding", dsp::to_string(m.parts)},
          {"clips", m.clips.size()},
          {"trained_with", m.trained_with}};
}
}  // namespace

namespace {
/// A ROUTER's answer to a REQ client: its identity, the empty delimiter, status, text.
void answer_control(zmq::socket_t& s, const std::string& client, const std::string& status,
                    const std::string& text) {
  std::array<zmq::const_buffer, 4> reply{zmq::buffer(client), zmq::const_buffer(nullptr, 0),
                                         zmq::buffer(status), zmq::buffer(text)};
  (void)zmq::send_multipart(s, reply, zmq::send_flags::dontwait);
}

std::string teaching_answer(const std::string& message, const TeachingSession& t,
                            nlohmann::json extra = nlohmann::json::object()) {
  extra["message"] = message;
  extra["teaching"] = nlohmann::json::parse(t.state_json(now_ns()));
  return json_text(extra);
}
}  // namespace

std::string Node::switch_limit_text(double wait_s) const {
  char b[200];
  std::snprintf(b, sizeof b,
                "model switches are limited to %.0f at once and %.0f a second: the next one in "
                "%.1f s",
                switches_.burst(), switches_.per_s(), wait_s);
  return b;
}

void Node::take_switch() {
  const auto now = steady::now();
  if (!switches_.try_take(now)) throw std::runtime_error(switch_limit_text(switches_.wait_s(now)));
}

void Node::serve_control() {
  // A few requests a round (each client has at most one outstanding: REQ), so a burst of
  // clients does not hold up the frames.
  for (int n = 0; n < 8; ++n) {
    std::vector<zmq::message_t> req;
    if (!zmq::recv_multipart(*control_, std::back_inserter(req), zmq::recv_flags::dontwait)) return;
    // [identity, "", command, ...] from a REQ socket; anything else has no one to answer
    if (req.size() < 3 || req[1].size() != 0) continue;
    const std::string client = req[0].to_string();
    const std::size_t parts = req.size() - 2;
    std::string status = "ok", answer;
    try {
      const std::string command = req[2].to_string();
      if ((command == "load" && parts == 3) || (command == "rollback" && parts == 1))
        take_switch();
      if (command == "load" && parts == 3) {
        start_loading(client, req[3].to_string(), std::move(req[4]));
        continue;  // answered when it is read
      } else if (command == "rollback" && parts == 1) {
        answer = roll_back_model();
      } else if (command == "show" && parts == 1) {
        answer = json_text({{"model", describe_model(*models_.get())},
                            {"previous", previous_ ? describe_model(*previous_) : nullptr},
                            {"teaching", teaching_ != nullptr}});
      } else if (command == "train" && parts <= 2) {
        start_training(client, parts == 2 ? req[3].to_string() : "");
        continue;  // answered when it is done
      } else {
        answer = teach_command(req, 2);
      }
    } catch (const std::exception& e) {
      status = "error";
      answer = e.what();
      log(LogLevel::warn, std::string("node: control command refused: ") + e.what());
    }
    answer_control(*control_, client, status, answer);
  }
}

std::string Node::teach_command(const std::vector<zmq::message_t>& req, std::size_t first) {
  const std::string command = req[first].to_string();
  const std::size_t parts = req.size() - first;
  const bool known = (command == "example" && parts == 3) || (command == "stop" && parts == 2) ||
                     (command == "undo" && parts == 1) || (command == "examples" && parts == 1);
  if (!known)
    throw std::runtime_error("'" + printable(command) + "' with " + std::to_string(parts) +
                             " parts is no command (load NAME JSON, show, rollback, example "
                             "STREAM LABEL, stop STREAM, undo, examples, train [OPTIONS])");
  if (!teaching_)
    throw std::runtime_error("'" + command +
                             "' needs a node started with --teach DIR (a session folder)");
  TeachingSession& t = *teaching_;
  if (command == "example") {
    const std::string stream = req[first + 1].to_string(), label = req[first + 2].to_string();
    t.start(stream, label);
    return teaching_answer("recording an example of " + label + " on " + stream, t);
  }
  if (command == "stop") {
    const Example e = t.stop(req[first + 1].to_string());
    char b[160];
    std::snprintf(b, sizeof b, "kept an example of %s on %s: %.1f s, %llu frames", e.label.c_str(),
                  e.stream.c_str(), e.end_s - e.start_s, static_cast<unsigned long long>(e.frames));
    return teaching_answer(b, t);
  }
  if (command == "undo") {
    const Example e = t.undo();
    return teaching_answer("forgot the example of " + e.label + " on " + e.stream, t);
  }
  return teaching_answer("", t);
}

void Node::start_training(const std::string& client, const std::string& options_json) {
  if (!teaching_) throw std::runtime_error("'train' needs a node started with --teach DIR");
  if (training_.valid()) throw std::runtime_error("a training is under way already");
  if (const double wait = switches_.wait_s(steady::now()); wait > 0)
    throw std::runtime_error(switch_limit_text(wait));
  ModelOptions options = few_shot_options(config_.pipeline);
  if (!options_json.empty()) {
    const auto j = nlohmann::json::parse(options_json, nullptr, false);
    if (!j.is_object()) throw std::runtime_error("train: the options are not a JSON object");
    for (const auto& [key, value] : j.items()) {
      if (key == "embedding" && value.is_string()) {
        options.parts = dsp::parse_embedding_parts(value.get<std::string>());
        std::erase_if(options.part_weights, [&](const dsp::PartWeight& w) {  // (keys in order)
          return dsp::unheld_weight(options.parts, {w}).has_value();
        });
      } else if (key == "part_weights" && value.is_string())
        options.part_weights = dsp::parse_part_weights(value.get<std::string>());
      else if (key == "false_unknown" && value.is_number() && value.get<double>() >= 0 &&
               value.get<double>() < 1)
        options.false_unknown = value.get<double>();
      else
        throw std::runtime_error("train: option '" + key +
                                 "' is none (embedding: \"a,b\", part_weights: \"a=0.4\", "
                                 "false_unknown: 0..1)");
    }
  }
  if (const auto part = dsp::unheld_weight(options.parts, options.part_weights))
    throw std::runtime_error("train: part_weights weighs " + std::string(dsp::to_string(*part)) +
                             ", which the embedding does not hold");
  teaching_->flush();  // every example's frames on disk before the thread reads them
  training_client_ = client;
  training_ = std::async(std::launch::async, [dir = teaching_->dir(), options, fd = wake_fd_] {
    // below the analysis: on a machine of two cores the streams keep their share
    (void)::setpriority(PRIO_PROCESS, static_cast<id_t>(::syscall(SYS_gettid)), 10);
    struct Wake {
      int fd;
      ~Wake() {
        const std::uint64_t one = 1;
        (void)!::write(fd, &one, sizeof one);
      }
    } wake{fd};
    return train_from_folder(dir, options);
  });
}

void Node::start_loading(const std::string& client, std::string name, zmq::message_t text) {
  if (loading_.valid()) throw std::runtime_error("a model is being read already");
  loading_client_ = client;
  // Off the receiving thread: a model of tens of MB takes a second or two to parse, which
  // would hold every stream's frames (updates paused 1.5 s for a 61 MB one)
  loading_ = std::async(std::launch::async,
                        [name = std::move(name), text = std::move(text), fd = wake_fd_] {
                          struct Wake {
                            int fd;
                            ~Wake() {
                              const std::uint64_t one = 1;
                              (void)!::write(fd, &one, sizeof one);
                            }
                          } wake{fd};
                          return Model::parse(text.to_string_view(), name);
                        });
}

void Node::finish_loading() {
  if (loading_.wait_for(std::chrono::seconds(0)) != std::future_status::ready) return;
  std::string status = "ok", answer;
  try {
    answer = use_model(loading_.get());
  } catch (const std::exception& e) {
    status = "error";
    answer = e.what();
    log(LogLevel::warn, std::string("node: control command refused: ") + e.what());
  }
  loading_ = {};
  answer_control(*control_, loading_client_, status, answer);
}

void Node::finish_training() {
  if (training_.wait_for(std::chrono::seconds(0)) != std::future_status::ready) return;
  std::string status = "ok", answer;
  try {
    TaughtModel taught = training_.get();
    const std::size_t examples = taught.examples;
    const double seconds = taught.seconds;
    const std::string path = taught.path;
    switches_.take(steady::now());  // (asked for when the training started: it is made)
    const std::string id = use_model(std::move(taught.model));
    char b[200];
    std::snprintf(b, sizeof b, "labelling with %s (from %zu examples, trained in %.2f s)",
                  id.c_str(), examples, seconds);
    answer = teaching_answer(
        b, *teaching_,
        {{"model", id}, {"path", path}, {"examples", examples}, {"train_s", seconds}});
  } catch (const std::exception& e) {
    status = "error";
    answer = std::string("train: ") + e.what();
    log(LogLevel::warn, "node: " + answer);
  }
  training_ = {};
  answer_control(*control_, training_client_, status, answer);
}

}  // namespace kinespec::stream
