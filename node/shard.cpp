#include "shard.hpp"

#include <algorithm>
#include <cmath>

#include "stream/log.hpp"
#include "stream/rate_schedule.hpp"
#include "stream/sequence_tracker.hpp"

namespace kinespec::node {

using namespace kinespec::stream;  // (the wire, its value types, files)
using namespace kinespec::learn;   // (the pipelines, the model)

using steady = std::chrono::steady_clock;

NodeCounters& NodeCounters::operator+=(const NodeCounters& o) {
  frames_in += o.frames_in;
  updates_out += o.updates_out;
  streams_refused += o.streams_refused;
  streams_closed += o.streams_closed;
  window_restarts += o.window_restarts;
  for (std::size_t r = 0; r < kDropReasons; ++r) drops[r] += o.drops[r];
  return *this;
}

void move_outgoing(std::vector<Outgoing>& from, std::size_t& from_count, std::vector<Outgoing>& to,
                   std::size_t& to_count) {
  if (to.size() < to_count + from_count) to.resize(to_count + from_count);
  for (std::size_t i = 0; i < from_count; ++i) {
    Outgoing& a = from[i];
    Outgoing& b = to[to_count++];
    std::swap(a.topic, b.topic);
    std::swap(a.body, b.body);
    b.receive_ns = a.receive_ns;
    b.is_update = a.is_update;
  }
  from_count = 0;
}

struct Shard::StreamState {
  StreamInfo info;
  std::string description_bytes;  // the envelope that described it, to recognise repeats cheaply
  std::unique_ptr<PerformerPipeline> pipeline;
  /// The stream's analyzer on the thread that ran it last (kept alive beyond that thread's
  /// cache, so more rates than a cache holds do not re-plan an FFT per frame), and its cache.
  std::shared_ptr<dsp::SpectrumAnalyzer> analyzer;
  const AnalyzerCache* analyzer_from = nullptr;
  std::unique_ptr<Labeller> labeller;
  std::string topic;
  SequenceTracker sequence;
  steady::time_point last_heard;
  std::uint64_t source = 0;          // the sender it is bound to
  bool proportions_checked = false;  // its skeleton against the model's, at its first frame
  // --publish-hz: the sequence from which the next update is due, the last published label
  double publish_due = 0;
  int published_label = -2;  // (none yet)
};

Shard::Shard(const ShardContext& context, ShardShared& shared, std::size_t index)
    : context_(context),
      index_(index),
      model_(context.models->get()),
      model_generation_(context.models->generation()),
      shared_(shared) {}

void Shard::follow_model() {
  const std::uint64_t g = context_.models->generation();
  if (g == model_generation_) return;
  auto next = context_.models->get();
  for (auto& [id, s] : streams_)
    s->labeller =
        std::make_unique<Labeller>(*next, double(context_.pipeline.hop_frames) / s->info.rate_hz);
  model_ = std::move(next);  // (the old labellers, which point to the old model, are gone)
  model_generation_ = g;
}

Shard::~Shard() = default;

std::vector<std::string> Shard::stream_ids() const {
  std::vector<std::string> out;
  for (const auto& [id, st] : streams_) out.push_back(id);
  return out;
}

void Shard::drop(DropReason r, const std::string& id) {
  ++counters_.drops[std::size_t(r)];
  if (!shared_.warned[std::size_t(r)].exchange(true, std::memory_order_relaxed))
    log(LogLevel::warn, std::string("dropping messages: ") + to_string(r) +
                            (id.empty() ? "" : " (stream " + id + ")") +
                            "; further drops are only counted (see the status topic)");
}

void Shard::ingest(std::string_view bytes, std::uint64_t receive_ns, AnalyzerCache& scratch,
                   std::uint64_t source) {
  follow_model();
  // Senders repeat their description every second (500 of them at once from one capture system):
  // an identical repeat only says the stream is alive, and costs a hash lookup of its bytes
  // instead of a parse (~2 us for 38 joints).
  if (is_description(bytes)) {
    if (auto it = by_description_.find(bytes); it != by_description_.end()) {
      if (it->second->source == source) {
        it->second->last_heard = steady::now();
        return;
      }  // from another sender: the full path decides
    }
  }
  if (auto why = parse_envelope(bytes, env_)) {
    drop(*why, "");
    return;
  }
  // Streams are routed to shards by the id peek_envelope reads: a message whose parsed id
  // routes elsewhere (peek gives up where protobuf does not) is refused, so one stream is
  // always one shard.
  const std::string& parsed =
      env_.has_description() ? env_.description().stream_id() : env_.frame().stream_id();
  if (shard_of_stream(parsed, context_.shards) != index_) {
    drop(DropReason::unroutable, "");
    return;
  }
  if (env_.has_description())
    on_description(env_.description(), bytes, scratch, source);
  else
    on_frame(env_.frame(), receive_ns, scratch, source);
}

void Shard::remember_description(StreamState& s, std::string_view bytes) {
  if (!s.description_bytes.empty()) by_description_.erase(s.description_bytes);
  s.description_bytes.assign(bytes);
  by_description_[s.description_bytes] = &s;  // the key views the state's own copy
}

void Shard::erase_stream(Streams::iterator it) {
  by_description_.erase(it->second->description_bytes);
  streams_.erase(it);  // frees the stream's memory
  shared_.active_streams.fetch_sub(1, std::memory_order_relaxed);
}

bool Shard::known_description(Streams::iterator it, const StreamInfo& info,
                              std::string_view bytes, std::uint64_t source) {
  StreamState& s = *it->second;
  if (s.source != source) {
    // Another sender for a live stream: a forger, or the real sender restarted on another
    // port. Its own source silent for a second decides: then the new one takes over.
    if (steady::now() - s.last_heard < std::chrono::seconds(1)) {
      drop(DropReason::foreign_source, s.info.stream_id);
      return true;
    }
    if (s.info == info) {  // the same session from a new port: rebind, keep the window
      s.source = source;
      s.last_heard = steady::now();
      remember_description(s, bytes);
      return true;
    }
  } else if (s.info == info) {  // the same description in other bytes (e.g. reordered)
    s.last_heard = steady::now();
    remember_description(s, bytes);
    return true;
  }
  // A new session (or a changed skeleton): the sender restarted. Its slot under the cap is
  // handed on to the new session.
  publish_ended(s, "restart");
  erase_stream(it);
  return false;
}

bool Shard::take_slot(const std::string& stream_id) {
  // The cap is shared by every shard: take a slot, or refuse.
  std::size_t n = shared_.active_streams.load(std::memory_order_relaxed);
  do {
    if (n >= context_.max_streams) {
      ++counters_.streams_refused;
      drop(DropReason::stream_cap, stream_id);
      return false;
    }
  } while (!shared_.active_streams.compare_exchange_weak(n, n + 1, std::memory_order_relaxed));
  return true;
}

std::unique_ptr<Shard::StreamState> Shard::new_stream(StreamInfo info, AnalyzerCache& scratch,
                                                      std::string& why) {
  const auto profile = profile_for(info);
  if (!profile) {
    why = "its joint names match no skeleton profile";
    return nullptr;
  }
  auto st = std::make_unique<StreamState>();
  try {
    st->pipeline =
        std::make_unique<PerformerPipeline>(context_.pipeline, info.rate_hz, info.body_height,
                                            *profile, context_.parts, info.up_axis_index());
    st->analyzer = scratch.get(st->pipeline->window_length(), st->pipeline->dt_s());
    st->analyzer_from = &scratch;
  } catch (const std::exception& e) {
    why = e.what();
    return nullptr;
  }
  st->labeller =
      std::make_unique<Labeller>(*model_, double(context_.pipeline.hop_frames) / info.rate_hz);
  st->topic = "f/" + info.stream_id;
  st->last_heard = steady::now();
  // A stream silent longer than the timeout is closed, so no honest frame is further ahead
  // than that many frames (plus a second of slack). One forged frame with sequence 2^63 made
  // every later honest frame 'late' and froze the stream.
  st->sequence = SequenceTracker(SequenceTracker::Limits::for_stream(
      info.rate_hz, context_.pipeline.max_bridge_s, context_.stream_timeout_s));
  log(LogLevel::info, "stream " + info.stream_id + " (session " + std::to_string(info.session) +
                          "): " + std::to_string(info.joint_names.size()) + " joints, " +
                          profile->name + ", " + std::to_string(info.rate_hz) + " Hz");
  st->info = std::move(info);
  return st;
}

void Shard::on_description(const wire::StreamDescription& d, std::string_view bytes,
                           AnalyzerCache& scratch, std::uint64_t source) {
  std::string why;
  auto info = from_wire(d, &why);
  if (!info) {
    drop(valid_stream_id(d.stream_id()) ? DropReason::bad_description : DropReason::bad_stream_id,
         "");
    log(LogLevel::debug, "bad description: " + why);
    return;
  }
  if (auto it = streams_.find(info->stream_id); it != streams_.end())
    if (known_description(it, *info, bytes, source)) return;
  if (!take_slot(info->stream_id)) return;
  const std::string id = info->stream_id;
  auto st = new_stream(std::move(*info), scratch, why);
  if (!st) {
    shared_.active_streams.fetch_sub(1, std::memory_order_relaxed);  // (the slot given back)
    drop(DropReason::bad_description, id);
    log(LogLevel::warn, "stream " + id + ": " + why + "; ignored");
    return;
  }
  st->source = source;
  remember_description(*st, bytes);
  streams_.emplace(id, std::move(st));
}

void Shard::on_frame(const wire::SkeletonFrame& f, std::uint64_t receive_ns, AnalyzerCache& scratch,
                     std::uint64_t source) {
  auto it = streams_.find(f.stream_id());
  if (it == streams_.end() || it->second->info.session != f.session()) {
    drop(valid_stream_id(f.stream_id()) ? DropReason::no_description : DropReason::bad_stream_id,
         f.stream_id());
    return;
  }
  StreamState& s = *it->second;
  if (s.source != source) {
    drop(DropReason::foreign_source, s.info.stream_id);
    return;
  }
  if (auto why = validate_frame(f, s.info.joint_names.size())) {
    drop(*why, s.info.stream_id);
    return;
  }
  const std::uint64_t seq = f.sequence();
  const SequenceTracker::Verdict v = s.sequence.next(seq);
  if (v.drop) {
    drop(*v.drop, s.info.stream_id);
    return;
  }
  if (v.restart_window) {
    s.pipeline->reset();
    ++counters_.window_restarts;
  }
  if (v.new_epoch)  // (at most one per kEpochFrames + 1 frames of the stream)
    log(LogLevel::info, "stream " + s.info.stream_id + ": frame numbers jumped to " +
                            std::to_string(seq) + " and ran on from there: a new epoch (the " +
                            "window starts again)");
  if (s.analyzer_from != &scratch) {  // this thread's analyzer: the only step that may allocate
    try {
      s.analyzer = scratch.get(s.pipeline->window_length(), s.pipeline->dt_s());
      s.analyzer_from = &scratch;
    } catch (const std::exception& e) {
      log(LogLevel::error, "stream " + s.info.stream_id + ": frame " + std::to_string(seq) +
                               " not analysed: " + e.what());
      return;
    }
  }
  s.last_heard = steady::now();
  ++counters_.frames_in;
  const float* quat = f.root_orientation_size() == 4 ? f.root_orientation().data() : nullptr;
  const std::span<const float> world(f.positions().data(), std::size_t(f.positions_size()));
  const PipelineOutput out = s.pipeline->push(world, quat, v.missing, *s.analyzer);
  if (!s.proportions_checked) {  // once a stream: a warning to check its profile
    s.proportions_checked = true;
    const std::string why = model_->unlike_skeleton(
        skeleton_proportions(world, s.pipeline->profile(), s.pipeline->body_height()));
    if (!why.empty())
      log(LogLevel::warn, "stream " + s.info.stream_id + ": skeleton unlike the model's (" + why +
                              "); check its profile with `kinespec profile`");
  }
  if (out.update) publish_update(s, out, f, receive_ns);
}

bool Shard::publish_due(StreamState& s, std::uint64_t seq, int label) const noexcept {
  const double period = s.info.rate_hz / context_.publish_hz;  // frames
  // on the schedule, or a label change (which goes out at once; the schedule stays)
  if (!take_if_due(s.publish_due, double(seq), period, 1e-9) && label == s.published_label)
    return false;
  s.published_label = label;
  return true;
}

Outgoing& Shard::next_out() {
  if (out_count_ == out_.size()) out_.emplace_back();
  return out_[out_count_++];
}

void Shard::publish_update(StreamState& s, const PipelineOutput& out, const wire::SkeletonFrame& f,
                           std::uint64_t receive_ns) {
  const WindowLabel& l = s.labeller->label(out);
  if (context_.publish_hz > 0 && !publish_due(s, f.sequence(), l.smoothed)) return;
  UpdateContent c;
  c.stream_id = s.info.stream_id;
  c.session = s.info.session;
  c.sequence = f.sequence();
  c.capture_time_ns = f.capture_time_ns();
  c.receive_time_ns = receive_ns;
  c.window_fill = out.fill;
  c.window_frames = std::uint32_t(out.window_frames);
  c.q1 = out.features.q1;
  c.qc = out.features.qc;
  c.label = model_->class_name(l.smoothed);
  c.raw_label = model_->class_name(l.raw);
  c.runner_up = model_->class_name(l.runner_up);
  c.confidence = l.confidence;
  c.distance_names = model_->classifier.names;
  c.model = model_->id;
  c.distances = l.distances;
  c.frames_bridged = std::uint32_t(s.pipeline->frames_bridged());
  Outgoing& o = next_out();
  o.topic.assign(s.topic);
  encode_update(c, context_.settings_msg, update_, o.body);  // the node appends the publish time
  o.receive_ns = receive_ns;
  o.is_update = true;
}

void Shard::publish_ended(StreamState& s, const std::string& reason) {
  Outgoing& o = next_out();  // after the stream's last updates
  o.topic.assign(s.topic);
  encode_ended(s.info.stream_id, s.info.session, s.sequence.last(), reason, now_ns(),
               context_.settings_msg, update_, o.body);
  o.receive_ns = 0;
  o.is_update = false;
  ++counters_.streams_closed;
  log(LogLevel::info, "stream " + s.info.stream_id + " ended (" + reason + ")");
}

void Shard::close_idle_streams() {
  const auto now = steady::now();
  const auto limit = std::chrono::duration<double>(context_.stream_timeout_s);
  for (auto it = streams_.begin(); it != streams_.end();) {
    if (now - it->second->last_heard > limit) {
      publish_ended(*it->second, "timeout");
      erase_stream(it++);
    } else {
      ++it;
    }
  }
}

void Shard::end_all(const std::string& reason) {
  for (auto& [id, s] : streams_) publish_ended(*s, reason);
  shared_.active_streams.fetch_sub(streams_.size(), std::memory_order_relaxed);
  streams_.clear();
  by_description_.clear();
}

void Shard::take_out(std::vector<Outgoing>& to, std::size_t& to_count) {
  move_outgoing(out_, out_count_, to, to_count);
}

}  // namespace kinespec::node
