#include "report.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>

#include "stream/recording.hpp"
#include "training.hpp"
#include "stream/wire.hpp"

namespace kinespec::learn {

using namespace kinespec::stream;  // (the wire, its value types, files)

double LevelStats::sd() const noexcept {
  if (!n) return NAN;
  const double m = mean();
  return std::sqrt(std::max(0.0, sum2 / double(n) - m * m));
}

namespace {

using Key = std::pair<std::string, std::uint32_t>;  // (stream, session)

/// Pass 1: every session's description and its frames' places by sequence.
struct Sessions {
  std::map<Key, StreamInfo> descriptions;
  std::map<Key, std::map<std::uint64_t, std::size_t>> frames;  // sequence -> record
  std::size_t bad_ids = 0;  // frames whose stream id is none (recorded as received: a hostile
                            // sender's too)
};

Sessions read_sessions(const RecordingIndex& index, RecordReader& reader) {
  Sessions out;
  wire::RecordEntry entry;
  for (std::size_t k = 0; k < index.records.size(); ++k) {
    const RecordPlace& r = index.records[k];
    reader.read(r, entry);
    if (r.frame) {
      const auto& f = entry.envelope().frame();
      if (!valid_stream_id(f.stream_id())) {
        ++out.bad_ids;
        continue;
      }
      out.frames[{f.stream_id(), f.session()}].emplace(f.sequence(), k);
    } else if (auto i = from_wire(entry.envelope().description())) {
      const Key key{i->stream_id, i->session};
      out.descriptions.insert_or_assign(key, std::move(*i));
    }
  }
  return out;
}

/// Pass 2, one session: streamed and labelled as the node does. `seconds` maps a receive time
/// to the report's time.
template <class Seconds>
PerformerReport report_session(const Key& key, const std::map<std::uint64_t, std::size_t>& seqs,
                               const StreamInfo& info, const mocap::ResolvedProfile& profile,
                               const Model& model, const RecordingIndex& index,
                               RecordReader& reader, AnalyzerCache& analyzers, Seconds seconds) {
  SessionStreamer streamer(info, profile, model.settings, analyzers, model.needed_parts());
  const double dt = double(model.settings.hop_frames) / info.rate_hz;
  Labeller labeller(model, dt);
  PerformerReport p;
  p.stream = key.first;
  p.session = key.second;
  p.start_s = seconds(index.records[seqs.begin()->second].receive_time_ns);
  p.end_s = p.start_s;
  std::map<std::string, LabelTime> by_label;
  wire::RecordEntry entry;
  for (const auto& [seq, k] : seqs) {
    reader.read(index.records[k], entry);
    const double t = seconds(index.records[k].receive_time_ns);
    p.start_s = std::min(p.start_s, t);
    p.end_s = std::max(p.end_s, t);
    const auto o = streamer.push(seq, entry.envelope().frame());
    if (!o) continue;
    const auto& l = labeller.label(*o);
    if (l.smoothed < 0) continue;
    const std::string& name = model.class_name(l.smoothed);
    ++p.updates;
    LabelTime& lt = by_label[name];
    lt.label = name;
    lt.seconds += dt;
    ++lt.updates;
    lt.q1.add(o->features.q1);
    lt.qc.add(o->features.qc);
    if (!p.spans.empty() && p.spans.back().label == name)
      p.spans.back().end_s = t;
    else
      p.spans.push_back({name, t, t});
  }
  for (auto& [name, lt] : by_label) p.labels.push_back(std::move(lt));
  std::stable_sort(p.labels.begin(), p.labels.end(),
                   [](const LabelTime& a, const LabelTime& b) { return a.seconds > b.seconds; });
  return p;
}

}  // namespace

RecordingReport report_recording(const std::string& path, const Model& model) {
  const RecordingIndex index = index_recording(path);
  RecordReader reader(path);
  RecordingReport out;
  out.recording = path;
  out.model = model.id;
  out.problems = index.problems(path);
  if (index.records.empty()) return out;
  std::uint64_t t0 = ~0ull, t1 = 0;
  for (const auto& r : index.records) {
    t0 = std::min(t0, r.receive_time_ns);
    t1 = std::max(t1, r.receive_time_ns);
  }
  out.duration_s = double(t1 - t0) * 1e-9;
  const auto seconds = [t0](std::uint64_t ns) { return double(ns - t0) * 1e-9; };
  const Sessions sessions = read_sessions(index, reader);
  if (sessions.bad_ids)
    out.problems.push_back(path + ": " + std::to_string(sessions.bad_ids) +
                           " frames whose stream id is no stream id ([A-Za-z0-9_.:-]{1,64}): "
                           "not labelled");
  AnalyzerCache analyzers(model.settings.weights);
  for (const auto& [key, seqs] : sessions.frames) {
    const std::string where = path + ": stream " + key.first + " (session " +
                              std::to_string(key.second) + ", " + std::to_string(seqs.size()) +
                              " frames)";
    const auto d = sessions.descriptions.find(key);
    if (d == sessions.descriptions.end()) {
      out.problems.push_back(where + ": no description recorded: not labelled");
      continue;
    }
    const auto profile = profile_for(d->second);
    if (!profile) {
      out.problems.push_back(where + ": its joint names match no skeleton profile: not labelled");
      continue;
    }
    out.performers.push_back(report_session(key, seqs, d->second, *profile, model, index, reader,
                                            analyzers, seconds));
  }
  return out;
}

}  // namespace kinespec::learn
