#include "room_state.hpp"

#include <algorithm>
#include <cmath>
#include <set>

#include "stream/json_text.hpp"
#include "update_json.hpp"

namespace kinespec::room {

using nlohmann::json;

void RoomState::add(const wire::FeatureUpdate& u, double t) {
  last_heard_t_ = t;
  PerformerState& p = performers_[u.stream_id()];
  if (u.ended()) {
    p.ended = true;
    p.ended_t = t;
    p.last.set_end_reason(u.end_reason());
    return;
  }
  if (p.ended) p = PerformerState{};  // a new session of the same stream
  p.last.CopyFrom(u);                 // (into its own buffers: no allocation in steady state)
  p.last_t = t;
  ++p.updates;
  if (const std::string& l = p.last.label(); !l.empty()) {
    if (!p.bands.empty() && p.bands.back().label == l && t - p.bands.back().t1 < 1)
      p.bands.back().t1 = t;
    else
      p.bands.push_back({t, t, l});
    while (p.bands.front().t1 < t - kTimelineS) p.bands.pop_front();
  }
  if (p.samples.empty() || t - p.samples.back().t >= 0.1) {
    const Sample s{t, p.last.q1(), p.last.qc()};
    p.samples.push_back(s);
    p.fresh.push_back(s);
    while (!p.samples.empty() && t - p.samples.front().t > history_s_) p.samples.pop_front();
  }
}

void RoomState::add(const wire::NodeStatus& s, double t) {
  last_heard_t_ = t;
  status_ = s;
  NodeSeen& n = nodes_[s.node()];
  if (n.t >= 0 && t > n.t)  // (a node that started again counts from 0: no rate across it)
    n.frames_per_s = s.frames_in() >= n.status.frames_in()
                         ? double(s.frames_in() - n.status.frames_in()) / (t - n.t)
                         : 0;
  n.status = s;
  n.t = t;
  fresh_status_ = true;
}

json RoomState::status_json(double t) const {
  json drops = json::object();
  std::uint64_t active = 0, frames_in = 0, updates_out = 0, refused = 0, closed = 0;
  double rate = 0, p50 = 0, p90 = 0, p99 = 0, max = 0;
  std::vector<const wire::NodeStatus*> live;
  for (const auto& [name, n] : nodes_) {
    if (t - n.t > 5) continue;  // a node that stopped or died (over NATS)
    const wire::NodeStatus& s = n.status;
    live.push_back(&s);
    active += s.active_streams();
    frames_in += s.frames_in();
    updates_out += s.updates_out();
    refused += s.streams_refused();
    closed += s.streams_closed();
    rate += n.frames_per_s;
    p50 = std::max(p50, s.latency_p50_us());
    p90 = std::max(p90, s.latency_p90_us());
    p99 = std::max(p99, s.latency_p99_us());
    max = std::max(max, s.latency_max_us());
    for (const auto& d : s.drops())
      drops[d.reason()] = drops.value(d.reason(), std::uint64_t(0)) + d.count();
  }
  json st = {{"active_streams", active}, {"frames_in", frames_in}, {"updates_out", updates_out},
             {"frames_per_s", rate},     {"latency_p50_us", p50},  {"latency_p90_us", p90},
             {"latency_p99_us", p99},    {"latency_max_us", max},  {"streams_refused", refused},
             {"streams_closed", closed}, {"drops", drops},         {"nodes", live.size()}};
  if (live.empty()) live.push_back(&status_);  // (none heard lately: what the last one said)
  add_models_and_recordings(st, live);
  return st;
}

void RoomState::add_models_and_recordings(json& st, std::span<const wire::NodeStatus* const> live) {
  // each node's model and recording; nodes that agree show one
  std::set<std::string> models, previous, paths;
  std::string errors;
  bool recording = false, failing = false;
  std::uint64_t records = 0, bytes = 0, lost_records = 0, lost_bytes = 0;
  for (const wire::NodeStatus* s : live) {
    if (!s->model().empty()) models.insert(s->model());
    if (!s->previous_model().empty()) previous.insert(s->previous_model());
    if (!s->has_recording()) continue;
    const auto& r = s->recording();
    recording = true;
    paths.insert(r.path());
    failing = failing || r.failing();
    if (!r.error().empty()) {
      if (!errors.empty()) errors += "; ";
      if (!s->node().empty()) errors.append(s->node()).append(": ");
      errors += r.error();
    }
    records += r.records();
    bytes += r.bytes();
    lost_records += r.lost_records();
    lost_bytes += r.lost_bytes();
  }
  auto joined = [](const std::set<std::string>& names, const char* between) {
    std::string out;
    for (const auto& n : names) {
      if (!out.empty()) out += between;
      out += n;
    }
    return out;
  };
  st["model"] = joined(models, " / ");
  st["previous_model"] = joined(previous, " / ");
  if (recording)
    st["recording"] = {
        {"path", joined(paths, ", ")}, {"failing", failing}, {"error", errors},
        {"records", records},          {"bytes", bytes},     {"lost_records", lost_records},
        {"lost_bytes", lost_bytes}};
}

json RoomState::sample_list(const auto& samples) {
  json a = json::array();
  for (const auto& s : samples)
    a.push_back({std::round(s.t * 1000) / 1000, finite_or_null(s.q1), finite_or_null(s.qc)});
  return a;
}

json RoomState::categories_json() const {
  json cats = json::array();
  for (const auto& [n, c] : categories) cats.push_back({{"name", n}, {"q1", c[0]}, {"qc", c[1]}});
  return cats;
}

std::string RoomState::hello(bool teach) const {
  json ps = json::array();
  for (const auto& [id, p] : performers_) {
    json bands = json::array();
    for (const auto& b : p.bands) bands.push_back({b.t0, b.t1, b.label});
    ps.push_back({{"stream_id", id}, {"samples", sample_list(p.samples)}, {"bands", bands}});
  }
  return stream::json_text(json{{"type", "hello"},
              {"version", KINESPEC_VERSION},
              {"node", node_},
              {"history_s", history_s_},
              {"categories", categories_json()},
              {"performers", ps},
              {"teach", teach},
              {"teaching", teaching}});
}

void RoomState::prune(double t) {
  // ended streams stay (greyed) for the history, then go
  for (auto it = performers_.begin(); it != performers_.end();)
    if (it->second.ended && t - it->second.ended_t > history_s_)
      it = performers_.erase(it);
    else
      ++it;
}

void RoomState::skip_tick(double t) {
  prune(t);
  for (auto& [id, p] : performers_) p.fresh.clear();
  fresh_status_ = false;
}

std::string RoomState::tick(double t) {
  prune(t);
  json ps = json::array(), samples = json::object();
  for (auto& [id, p] : performers_) {
    json j = update_json(p.last, false);
    j["stream_id"] = id;
    j["ended"] = p.ended;
    j["updates"] = p.updates;
    j["age_s"] = t - p.last_t;
    ps.push_back(std::move(j));
    if (!p.fresh.empty()) samples[id] = sample_list(p.fresh);
    p.fresh.clear();
  }
  json st = nullptr;
  if (fresh_status_) {
    st = status_json(t);
    fresh_status_ = false;
  }
  return stream::json_text(json{
      {"type", "tick"},     {"t", t},      {"node_silent_s", t - last_heard_t_}, {"performers", ps},
      {"samples", samples}, {"status", st}});
}

}  // namespace kinespec::room
