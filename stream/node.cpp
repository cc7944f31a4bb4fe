#include "node.hpp"

#include <algorithm>
#include <cmath>

#include "log.hpp"

namespace kinespec::stream {

using steady = std::chrono::steady_clock;

struct Node::StreamState {
  StreamInfo info;
  std::string description_bytes;  // the envelope that described it, to recognise repeats cheaply
  mocap::ResolvedProfile profile;
  std::unique_ptr<PerformerPipeline> pipeline;
  std::string topic;
  bool have_seq = false;
  std::uint64_t last_seq = 0;
  std::uint64_t seen = 0;  // bit k: last_seq - k was seen (k < 64)
  steady::time_point last_heard;
  std::size_t max_bridge = 0;
  std::uint64_t restart_jump = 0;
};

namespace {

std::optional<mocap::ResolvedProfile> profile_for(const StreamInfo& info) {
  for (const auto& p : mocap::builtin_profiles())
    if (p.name == info.skeleton_profile)
      if (auto r = mocap::resolve(p, info.joint_names)) return r;
  try {
    return mocap::detect_profile(info.joint_names);
  } catch (const std::exception&) {
    return std::nullopt;
  }
}

}  // namespace

Node::Node(NodeConfig config, Model model)
    : config_(std::move(config)),
      model_(std::move(model)),
      classifier_(model_.classifier()),
      analyzers_(config_.pipeline.weights),
      ctx_(1) {
  config_.pipeline.validate();
  if (const std::string m = model_.mismatch(config_.pipeline); !m.empty())
    throw std::runtime_error(
        "the model was trained with other settings: " + m +
        " (retrain it with kinespec train, or run the node with the model's settings)");
  pub_ = std::make_unique<zmq::socket_t>(ctx_, zmq::socket_type::pub);
  pub_->set(zmq::sockopt::sndhwm, config_.pub_hwm);
  pub_->set(zmq::sockopt::linger, 500);
  pub_endpoint_ = bind_socket(*pub_, config_.pub);
  for (const auto& ep : config_.zmq_pull) {
    auto s = std::make_unique<zmq::socket_t>(ctx_, zmq::socket_type::pull);
    s->set(zmq::sockopt::rcvhwm, 100000);
    s->set(zmq::sockopt::linger, 0);
    pull_endpoints_.push_back(bind_socket(*s, ep));
    inputs_.push_back(std::move(s));
  }
  for (const auto& ep : config_.zmq_sub) {
    auto s = std::make_unique<zmq::socket_t>(ctx_, zmq::socket_type::sub);
    s->set(zmq::sockopt::rcvhwm, 100000);
    s->set(zmq::sockopt::linger, 0);
    s->set(zmq::sockopt::subscribe, "");
    try {
      s->connect(ep);
    } catch (const zmq::error_t& e) {
      throw std::runtime_error("zmq " + ep + ": cannot connect: " + e.what());
    }
    inputs_.push_back(std::move(s));
  }
  for (const auto& ep : config_.udp) udp_.push_back(std::make_unique<UdpReceiver>(ep));
  auto& sm = settings_msg_;
  sm.set_filter(dsp::to_string(config_.pipeline.filter));
  sm.set_order(config_.pipeline.order);
  sm.set_cutoff_hz(config_.pipeline.cutoff_hz);
  sm.set_ripple_db(config_.pipeline.ripple_db);
  sm.set_window_s(config_.pipeline.window_s);
  sm.set_hop_frames(config_.pipeline.hop_frames);
  sm.set_k1(config_.pipeline.weights.k1);
  sm.set_k2(config_.pipeline.weights.k2);
}

Node::~Node() = default;

std::vector<std::string> Node::udp_endpoints() const {
  std::vector<std::string> v;
  for (const auto& u : udp_) v.push_back(u->describe());
  return v;
}

void Node::drop(DropReason r, const std::string& id) {
  ++counters_.drops[std::size_t(r)];
  if (!warned_[std::size_t(r)]) {
    warned_[std::size_t(r)] = true;
    log(LogLevel::warn, std::string("dropping messages: ") + to_string(r) +
                            (id.empty() ? "" : " (stream " + id + ")") +
                            "; further drops are only counted (see the status topic)");
  }
}

void Node::ingest(std::string_view bytes, std::uint64_t receive_ns) {
  // Senders repeat their description every second (500 of them at once from one capture system):
  // an identical repeat only says the stream is alive, and costs a hash lookup of its bytes
  // instead of a parse (~2 us for 38 joints). 0x0A = field 1 (description), length-delimited.
  if (!bytes.empty() && bytes[0] == 0x0A) {
    if (auto it = by_description_.find(bytes); it != by_description_.end()) {
      it->second->last_heard = steady::now();
      return;
    }
  }
  if (auto why = parse_envelope(bytes, env_)) {
    drop(*why, "");
    return;
  }
  if (env_.has_description())
    on_description(env_.description(), bytes);
  else
    on_frame(env_.frame(), receive_ns);
}

void Node::remember_description(StreamState& s, std::string_view bytes) {
  if (!s.description_bytes.empty()) by_description_.erase(s.description_bytes);
  s.description_bytes.assign(bytes);
  by_description_[s.description_bytes] = &s;  // the key views the state's own copy
}

void Node::erase_stream(Streams::iterator it) {
  by_description_.erase(it->second->description_bytes);
  streams_.erase(it);  // frees the stream's memory
}

void Node::on_description(const wire::StreamDescription& d, std::string_view bytes) {
  std::string why;
  auto info = from_wire(d, &why);
  if (!info) {
    drop(valid_stream_id(d.stream_id()) ? DropReason::bad_description : DropReason::bad_stream_id,
         "");
    log(LogLevel::debug, "bad description: " + why);
    return;
  }
  auto it = streams_.find(info->stream_id);
  if (it != streams_.end()) {
    StreamState& s = *it->second;
    if (s.info == *info) {  // the same description in other bytes (e.g. fields reordered)
      s.last_heard = steady::now();
      remember_description(s, bytes);
      return;
    }
    // A new session (or a changed skeleton): the sender restarted.
    publish_ended(s, "restart");
    erase_stream(it);
  } else if (streams_.size() >= config_.max_streams) {
    ++counters_.streams_refused;
    drop(DropReason::stream_cap, info->stream_id);
    return;
  }
  auto profile = profile_for(*info);
  if (!profile) {
    drop(DropReason::bad_description, info->stream_id);
    log(LogLevel::warn,
        "stream " + info->stream_id + ": its joint names match no skeleton profile; ignored");
    return;
  }
  auto st = std::make_unique<StreamState>();
  try {
    st->pipeline = std::make_unique<PerformerPipeline>(config_.pipeline, info->rate_hz,
                                                       info->body_height, *profile, analyzers_);
  } catch (const std::exception& e) {
    drop(DropReason::bad_description, info->stream_id);
    log(LogLevel::warn, "stream " + info->stream_id + ": " + e.what() + "; ignored");
    return;
  }
  st->info = std::move(*info);
  remember_description(*st, bytes);
  st->profile = *profile;
  st->topic = "f/" + st->info.stream_id;
  st->last_heard = steady::now();
  st->max_bridge =
      static_cast<std::size_t>(std::floor(config_.pipeline.max_bridge_s * st->info.rate_hz));
  st->restart_jump = static_cast<std::uint64_t>(std::ceil(2.0 * st->info.rate_hz));
  log(LogLevel::info, "stream " + st->info.stream_id + " (session " +
                          std::to_string(st->info.session) +
                          "): " + std::to_string(st->info.joint_names.size()) + " joints, " +
                          profile->name + ", " + std::to_string(st->info.rate_hz) + " Hz");
  const std::string key = st->info.stream_id;
  streams_.emplace(key, std::move(st));
}

void Node::on_frame(const wire::SkeletonFrame& f, std::uint64_t receive_ns) {
  auto it = streams_.find(f.stream_id());
  if (it == streams_.end() || it->second->info.session != f.session()) {
    drop(valid_stream_id(f.stream_id()) ? DropReason::no_description : DropReason::bad_stream_id,
         f.stream_id());
    return;
  }
  StreamState& s = *it->second;
  if (auto why = validate_frame(f, s.info.joint_names.size())) {
    drop(*why, s.info.stream_id);
    return;
  }
  unsigned missing = 0;
  const std::uint64_t seq = f.sequence();
  if (s.have_seq) {
    if (seq == s.last_seq) {
      drop(DropReason::duplicate, s.info.stream_id);
      return;
    }
    if (seq < s.last_seq) {
      const std::uint64_t back = s.last_seq - seq;
      if (back > s.restart_jump && seq < s.restart_jump) {
        // sequence numbers started again without a new session: a restarted sender
        s.pipeline->reset();
        s.seen = 0;
        ++counters_.window_restarts;
      } else if (back < 64 && ((s.seen >> back) & 1)) {
        drop(DropReason::duplicate, s.info.stream_id);
        return;
      } else {
        drop(DropReason::late, s.info.stream_id);
        return;
      }
    } else {
      const std::uint64_t gap = seq - s.last_seq - 1;
      if (gap > s.max_bridge) {
        s.pipeline->reset();
        ++counters_.window_restarts;
      } else {
        missing = unsigned(gap);
      }
      const std::uint64_t shift = seq - s.last_seq;
      s.seen = shift >= 64 ? 0 : s.seen << shift;
    }
  }
  // Every path that reaches here accepts the frame as the stream's newest.
  s.last_seq = seq;
  s.have_seq = true;
  s.seen |= 1;
  s.last_heard = steady::now();
  ++counters_.frames_in;
  const float* quat = f.root_orientation_size() == 4 ? f.root_orientation().data() : nullptr;
  const PipelineOutput out = s.pipeline->push(
      std::span<const float>(f.positions().data(), std::size_t(f.positions_size())), quat, missing);
  if (out.update) publish_update(s, out, f, receive_ns);
}

void Node::publish_update(StreamState& s, const PipelineOutput& out, const wire::SkeletonFrame& f,
                          std::uint64_t receive_ns) {
  auto& u = update_;
  u.Clear();
  u.set_stream_id(s.info.stream_id);
  u.set_session(s.info.session);
  u.set_sequence(f.sequence());
  u.set_capture_time_ns(f.capture_time_ns());
  u.set_receive_time_ns(receive_ns);
  u.set_window_fill(out.fill);
  u.set_window_frames(std::uint32_t(out.window_frames));
  u.set_q1(out.features.q1);
  u.set_qc(out.features.qc);
  int nearest = -1;
  u.set_label(
      label_point(model_, classifier_, out, config_.pipeline.min_fill, distances_, &nearest));
  for (std::size_t i = 0; i < distances_.size(); ++i) {
    auto* d = u.add_distances();
    d->set_name(model_.categories[i].name);
    d->set_distance(distances_[i]);
  }
  *u.mutable_settings() = settings_msg_;
  u.set_frames_bridged(std::uint32_t(s.pipeline->frames_bridged()));
  // Updates are queued and handed to ZeroMQ by flush_pending(), which stamps publish_time:
  // serialise now without it, flush_pending() appends the field.
  if (pending_count_ == pending_.size()) pending_.emplace_back();
  Pending& p = pending_[pending_count_++];
  if (pending_count_ == 1) pending_since_ = steady::now();
  p.topic.assign(s.topic);
  u.clear_publish_time_ns();
  u.SerializeToString(&p.body);
  p.receive_ns = receive_ns;
  if (pending_count_ >= 64 || config_.coalesce_us <= 0) flush_pending();
}

void Node::send_message(const std::string& topic, const std::string& body) {
  (void)pub_->send(zmq::buffer(topic), zmq::send_flags::sndmore | zmq::send_flags::dontwait);
  (void)pub_->send(zmq::buffer(body), zmq::send_flags::dontwait);
}

void Node::flush_pending() {
  const std::uint64_t pub_ns = now_ns();
  for (std::size_t i = 0; i < pending_count_; ++i) {
    Pending& p = pending_[i];
    // Appending a field to a serialised message is valid protobuf (publish_time_ns was cleared
    // before serialising): tag (field 6, varint) then the value.
    p.body.push_back(char(6 << 3));
    append_varint(p.body, pub_ns);
    send_message(p.topic, p.body);
    ++counters_.updates_out;
    latencies_us_.add(pub_ns > p.receive_ns ? (pub_ns - p.receive_ns) / 1000 : 0);
  }
  pending_count_ = 0;
}

void Node::publish_ended(StreamState& s, const std::string& reason) {
  auto& u = update_;
  u.Clear();
  u.set_stream_id(s.info.stream_id);
  u.set_session(s.info.session);
  u.set_sequence(s.last_seq);
  u.set_ended(true);
  u.set_end_reason(reason);
  u.set_publish_time_ns(now_ns());
  *u.mutable_settings() = settings_msg_;
  u.SerializeToString(&out_);
  flush_pending();  // the stream's last updates go out before its 'ended'
  send_message(s.topic, out_);
  ++counters_.streams_closed;
  log(LogLevel::info, "stream " + s.info.stream_id + " ended (" + reason + ")");
}

void Node::publish_status() {
  auto& st = status_;
  st.Clear();
  st.set_time_ns(now_ns());
  st.set_frames_in(counters_.frames_in);
  st.set_updates_out(counters_.updates_out);
  for (std::size_t r = 0; r < kDropReasons; ++r) {
    auto* d = st.add_drops();
    d->set_reason(to_string(DropReason(r)));
    d->set_count(counters_.drops[r]);
  }
  st.set_active_streams(std::uint32_t(streams_.size()));
  st.set_streams_refused(counters_.streams_refused);
  st.set_streams_closed(counters_.streams_closed);
  st.set_max_round_us(max_round_us_);
  max_round_us_ = 0;
  if (latencies_us_.count()) {
    st.set_latency_p50_us(latencies_us_.percentile(0.50));
    st.set_latency_p90_us(latencies_us_.percentile(0.90));
    st.set_latency_p99_us(latencies_us_.percentile(0.99));
    st.set_latency_max_us(double(latencies_us_.max()));
    latencies_us_.clear();
  }
  st.SerializeToString(&out_);
  static const std::string topic = "status";
  send_message(topic, out_);
}

void Node::close_idle_streams() {
  const auto now = steady::now();
  const auto limit = std::chrono::duration<double>(config_.stream_timeout_s);
  for (auto it = streams_.begin(); it != streams_.end();) {
    if (now - it->second->last_heard > limit) {
      publish_ended(*it->second, "timeout");
      erase_stream(it++);
    } else {
      ++it;
    }
  }
}

void Node::run(const std::atomic<bool>& stop) {
  std::vector<zmq::socket_t*> zs;
  for (auto& s : inputs_) zs.push_back(s.get());
  std::vector<int> fds;
  for (auto& u : udp_) fds.push_back(u->native_handle());
  Poller poller(zs, fds);
  auto next_status = steady::now() + std::chrono::duration_cast<steady::duration>(
                                         std::chrono::duration<double>(config_.status_interval_s));
  auto next_sweep = steady::now() + std::chrono::milliseconds(100);
  zmq::message_t msg;
  bool busy = false;
  std::uint64_t window_start_count = 0;
  auto window_start = steady::now();
  while (!stop.load(std::memory_order_relaxed)) {
    // Light load: flush as soon as the inputs are idle (poll 0). Heavy load (> 20000 messages/s
    // over the last 10 ms): wait up to 1 ms for more, so a batch gathers.
    const int wait_ms = !pending_count_ ? 20 : (busy ? 1 : 0);
    const bool idle = !poller.wait(wait_ms);
    const auto round_start = steady::now();
    // Drain at most a bounded batch per socket and round, so no input starves the others.
    for (std::size_t i = 0; i < zs.size(); ++i) {
      if (!poller.readable(i)) continue;
      for (int n = 0; n < 4096 && zs[i]->recv(msg, zmq::recv_flags::dontwait); ++n)
        ingest(std::string_view(static_cast<const char*>(msg.data()), msg.size()), now_ns());
    }
    for (std::size_t i = 0; i < udp_.size(); ++i) {
      if (!poller.readable(zs.size() + i)) continue;
      for (int n = 0; n < 64; ++n) {  // up to 64 x 64 datagrams per round
        const auto& batch = udp_[i]->receive_batch();
        if (batch.empty()) break;
        const std::uint64_t t = now_ns();
        for (const auto d : batch) ingest(d, t);
      }
    }
    const auto now = steady::now();
    max_round_us_ = std::max(max_round_us_,
                             std::chrono::duration<double, std::micro>(now - round_start).count());
    if (now - window_start >= std::chrono::milliseconds(10)) {
      const std::uint64_t total = counters_.frames_in;
      busy = double(total - window_start_count) /
                 std::chrono::duration<double>(now - window_start).count() >
             20000;
      window_start_count = total;
      window_start = now;
    }
    if (pending_count_ &&
        (idle ||
         now - pending_since_ >= std::chrono::duration<double, std::micro>(config_.coalesce_us)))
      flush_pending();
    if (now >= next_sweep) {
      close_idle_streams();
      next_sweep = now + std::chrono::milliseconds(100);
    }
    if (now >= next_status) {
      publish_status();
      next_status += std::chrono::duration_cast<steady::duration>(
          std::chrono::duration<double>(config_.status_interval_s));
      if (next_status < now) next_status = now;
    }
  }
  flush_pending();
  for (auto& [id, s] : streams_) publish_ended(*s, "shutdown");
  streams_.clear();
  by_description_.clear();
  publish_status();
}

}  // namespace kinespec::stream
