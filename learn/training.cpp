#include "training.hpp"


#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <optional>
#include <sstream>
#include <stdexcept>

#include "stream/recording.hpp"
#include "stream/text.hpp"
#include "stream/sequence_tracker.hpp"
#include "stream/wire.hpp"

namespace kinespec::learn {

using namespace kinespec::stream;  // (the wire, its value types, files)

namespace {

ClipWindow window_of(std::uint64_t frame, const PipelineOutput& o) {
  ClipWindow w;
  w.frame = frame;
  w.fill = o.fill;
  w.mean_speed = o.mean_speed;
  w.posture_spread = o.posture_spread;
  w.features = o.features;
  w.embedding.assign(o.embedding.begin(), o.embedding.end());
  return w;
}

std::string seconds_text(double s) {
  char b[32];
  std::snprintf(b, sizeof b, "%.1f", s);
  return b;
}

}  // namespace

PipelineOutput ClipWindow::output() const noexcept {
  PipelineOutput o;
  o.update = true;
  o.features = features;
  o.fill = fill;
  o.mean_speed = mean_speed;
  o.posture_spread = posture_spread;
  o.embedding = embedding;
  return o;
}

std::vector<ClipWindow> stream_clip(const mocap::LoadedClip& lc, const PipelineSettings& settings,
                                    AnalyzerCache& analyzers, dsp::PartMask parts) {
  PerformerPipeline pipe(settings, lc.clip.rate_hz(), lc.body_height, lc.profile, parts);
  const auto analyzer = analyzers.get(pipe.window_length(), pipe.dt_s());
  std::vector<ClipWindow> out;
  mocap::Pose pose;
  std::vector<float> xyz;
  std::array<float, 4> quat{};
  for (std::size_t f = 0; f < lc.clip.frames; ++f) {
    mocap::world_frame(lc, f, pose, xyz, quat);
    const auto o = pipe.push(xyz, quat.data(), 0, *analyzer);
    if (o.update) out.push_back(window_of(f, o));
  }
  return out;
}

Proportions clip_proportions(const mocap::LoadedClip& lc) {
  mocap::Pose pose;
  std::vector<float> xyz;
  std::array<float, 4> quat{};
  mocap::world_frame(lc, 0, pose, xyz, quat);
  return skeleton_proportions(xyz, lc.profile, lc.body_height);
}


std::vector<LabelledRange> read_ranges(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path + ": cannot open the ranges file");
  std::vector<LabelledRange> out;
  std::string line;
  for (std::size_t n = 1; std::getline(in, line); ++n) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty() || line[0] == '#' || (n == 1 && line.rfind("stream", 0) == 0)) continue;
    std::vector<std::string> f;
    std::stringstream ss(line);
    for (std::string cell; std::getline(ss, cell, '\t');) f.push_back(cell);
    const auto fail = [&](const std::string& what) {
      throw std::runtime_error(path + ":" + std::to_string(n) + ": " + what +
                               " (expected stream<TAB>start<TAB>end<TAB>label, seconds)");
    };
    if (f.size() != 4) fail(std::to_string(f.size()) + " fields");
    LabelledRange r{f[0], f[3], 0, 0, n};
    // (append, not "'" + ...: GCC 12 warns of a -Wrestrict it imagines, bug 105329)
    if (!valid_stream_id(r.stream))
      fail(std::string(1, '\'').append(printable(r.stream)).append("' is no stream id"));
    if (const auto why = label_problem(r.label); !why.empty()) fail(why);
    const auto number = [&](const std::string& text, const char* what) {
      std::size_t used = 0;
      double v = NAN;
      try {
        v = std::stod(text, &used);
      } catch (const std::logic_error&) {
        used = 0;
      }
      if (used == 0 || used != text.size())
        fail(std::string(what) + " '" + text + "' is no number");
      return v;
    };
    r.start_s = number(f[1], "start");
    r.end_s = number(f[2], "end");
    if (!(r.start_s >= 0 && r.end_s > r.start_s && std::isfinite(r.end_s)))
      fail("the range " + f[1] + " to " + f[2] + " s is empty or negative");
    out.push_back(std::move(r));
  }
  return out;
}

std::vector<LabelledWindows> stream_recorded_ranges(const std::string& path,
                                                    const std::vector<LabelledRange>& ranges,
                                                    const PipelineSettings& settings,
                                                    AnalyzerCache& analyzers, dsp::PartMask parts) {
  const RecordingIndex index = index_recording(path);
  RecordReader reader(path);
  std::uint64_t t0 = ~0ull;
  for (const auto& r : index.records) t0 = std::min(t0, r.receive_time_ns);
  const std::string file = std::filesystem::path(path).filename().string();
  std::vector<LabelledWindows> out;
  wire::RecordEntry entry;
  // every stream's descriptions with their receive times, read once for all the ranges
  std::map<std::string, std::vector<std::pair<std::uint64_t, StreamInfo>>> descriptions;
  for (const auto& r : index.records) {
    if (r.frame) continue;
    reader.read(r, entry);
    if (auto i = from_wire(entry.envelope().description()))
      descriptions[i->stream_id].emplace_back(r.receive_time_ns, std::move(*i));
  }
  for (const LabelledRange& range : ranges) {
    const auto fail = [&](const std::string& what) {
      throw std::runtime_error(path + ": the range of line " + std::to_string(range.line) +
                               " (stream " + range.stream + ", " + seconds_text(range.start_s) +
                               " to " + seconds_text(range.end_s) + " s): " + what);
    };
    const auto from = t0 + std::uint64_t(range.start_s * 1e9);
    const auto to = t0 + std::uint64_t(range.end_s * 1e9);
    const auto described_ever = descriptions.find(range.stream);
    if (described_ever == descriptions.end() || described_ever->second.front().first > to)
      fail("the recording has no description of it");
    // its frames per session (a sender that restarted, a looping replay), each session's in
    // sequence order (a repeated sequence once), the sessions in the order they began
    std::map<std::uint32_t, std::map<std::uint64_t, wire::SkeletonFrame>> frames;
    std::vector<std::uint32_t> order;
    for (const auto& r : index.records) {
      if (!r.frame || r.receive_time_ns < from || r.receive_time_ns > to) continue;
      reader.read(r, entry);
      const auto& f = entry.envelope().frame();
      if (f.stream_id() != range.stream) continue;
      auto [it, fresh] = frames.try_emplace(f.session());
      if (fresh) order.push_back(f.session());
      it->second.emplace(f.sequence(), f);
    }
    LabelledWindows lw;
    lw.category = range.label;
    lw.name = range.label + "/" + file + "#" + range.stream + "@" + seconds_text(range.start_s) +
              "-" + seconds_text(range.end_s);
    lw.take = lw.name;
    lw.subject = range.stream;
    std::size_t streamed = 0;
    bool described = false;
    for (const std::uint32_t session : order) {
      // as the node streamed it: each session from its description (the last one sent before
      // the range ends), its window started again
      std::optional<StreamInfo> info;
      for (const auto& [t, i] : described_ever->second)
        if (t <= to && i.session == session) info = i;
      if (!info) continue;  // (the node dropped these frames too)
      described = true;
      const auto profile = profile_for(*info);
      if (!profile) fail("its joint names match no skeleton profile");
      SessionStreamer streamer(*info, *profile, settings, analyzers, parts);
      lw.rate_hz = info->rate_hz;
      for (const auto& [seq, f] : frames[session]) {
        if (validate_frame(f, info->joint_names.size())) continue;
        ++streamed;
        if (const auto o = streamer.push(seq, f)) lw.windows.push_back(window_of(seq, *o));
      }
    }
    if (!described && !frames.empty()) fail("the recording has no description of it");
    if (streamed == 0) fail("no frame of it was received then");
    out.push_back(std::move(lw));
  }
  return out;
}

SessionStreamer::SessionStreamer(const StreamInfo& info, const mocap::ResolvedProfile& profile,
                                 const PipelineSettings& settings, AnalyzerCache& analyzers,
                                 dsp::PartMask parts)
    : joints_(info.joint_names.size()),
      rate_hz_(info.rate_hz),
      pipe_(settings, info.rate_hz, info.body_height, profile, parts, info.up_axis_index()),
      analyzer_(analyzers.get(pipe_.window_length(), pipe_.dt_s())),
      sequence_(SequenceTracker::Limits::for_stream(info.rate_hz, settings.max_bridge_s,
                                                    settings.window_s + 1.0)) {}

std::optional<PipelineOutput> SessionStreamer::push(std::uint64_t seq,
                                                    const wire::SkeletonFrame& f) {
  if (validate_frame(f, joints_)) return std::nullopt;
  const SequenceTracker::Verdict v = sequence_.next(seq);
  if (v.drop) return std::nullopt;
  if (v.restart_window) pipe_.reset();
  const float* quat = f.root_orientation_size() == 4 ? f.root_orientation().data() : nullptr;
  const auto o =
      pipe_.push(std::span<const float>(f.positions().data(), std::size_t(f.positions_size())),
                 quat, v.missing, *analyzer_);
  if (!o.update) return std::nullopt;
  return o;
}

bool is_training_window(const ClipWindow& w, const PipelineSettings& s, double still_speed,
                        double still_spread) noexcept {
  return full_enough(w.fill, s.min_fill) &&
         !is_still(w.mean_speed, w.posture_spread, w.features, still_speed, still_spread);
}

Model train_model(const std::vector<LabelledWindows>& clips, const ModelOptions& o) {
  std::vector<const LabelledWindows*> all;
  for (const auto& c : clips) all.push_back(&c);
  return train_model(all, o);
}

Model train_model(const std::vector<const LabelledWindows*>& clips, const ModelOptions& o) {
  std::map<std::string, int> cat_index;
  std::vector<std::string> names;
  std::size_t rows = 0;
  for (const auto* c : clips)
    for (const auto& w : c->windows)
      if (is_training_window(w, o.settings, o.still_speed, o.still_spread)) {
        if (cat_index.emplace(c->category, int(names.size())).second) names.push_back(c->category);
        ++rows;
      }
  if (names.size() < 2) throw std::runtime_error("fewer than 2 categories have a training window");
  const auto indices = dsp::embedding_indices(o.parts);
  Eigen::MatrixXd x(Eigen::Index(rows), Eigen::Index(indices.size()));

  std::vector<int> labels, groups, takes;
  labels.reserve(rows);
  groups.reserve(rows);
  takes.reserve(rows);
  std::map<std::string, int> take_index;  // a clip's copies (formats, tempos) share its take
  Model m;
  for (std::size_t ci = 0; ci < clips.size(); ++ci) {
    bool used = false;
    for (const auto& w : clips[ci]->windows) {
      if (!is_training_window(w, o.settings, o.still_speed, o.still_spread)) continue;
      const auto r = Eigen::Index(labels.size());
      for (std::size_t d = 0; d < indices.size(); ++d)
        x(r, Eigen::Index(d)) = w.embedding[std::size_t(indices[d])];
      labels.push_back(cat_index.at(clips[ci]->category));
      groups.push_back(int(ci));
      const std::string& take = clips[ci]->take.empty() ? clips[ci]->name : clips[ci]->take;
      takes.push_back(take_index.try_emplace(take, int(take_index.size())).first->second);
      used = true;
    }
    if (used) m.clips.push_back(clips[ci]->name);
    if (used && clips[ci]->proportions) {
      if (m.proportion_range.empty())
        for (const double v : *clips[ci]->proportions) m.proportion_range.push_back({v, v});
      for (std::size_t s = 0; s < dsp::kSegments; ++s) {
        auto& [lo, hi] = m.proportion_range[s];
        lo = std::min(lo, (*clips[ci]->proportions)[s]);
        hi = std::max(hi, (*clips[ci]->proportions)[s]);
      }
    }
  }
  static_cast<ModelOptions&>(m) = o;
  // (q1, qc) per category: the mean of its clips' mean points, as the classifier's centroids
  Eigen::MatrixXd q(Eigen::Index(labels.size()), 2);
  {
    Eigen::Index r = 0;
    for (const auto* c : clips)
      for (const auto& w : c->windows)
        if (is_training_window(w, o.settings, o.still_speed, o.still_spread))
          q.row(r++) << w.features.q1, w.features.qc;
  }
  std::vector<Eigen::Index> all(labels.size());
  for (std::size_t r = 0; r < all.size(); ++r) all[r] = Eigen::Index(r);
  const auto fc = dsp::mean_of_group_means(q, labels, groups, all, Eigen::Index(names.size()));
  for (Eigen::Index i = 0; i < fc.centroids.rows(); ++i)
    m.feature_centroids.push_back({fc.centroids(i, 0), fc.centroids(i, 1)});
  m.classifier = dsp::EmbeddingClassifier::train(
      std::move(x), labels, groups, names,
      {indices, o.lda, o.shrinkage, o.false_unknown, dsp::index_weights(o.parts, o.part_weights)},
      takes);
  return m;
}

ClipLabels label_clip(const Model& model, const LabelledWindows& clip) {
  ClipLabels out;
  const double dt = double(model.settings.hop_frames) / clip.rate_hz;
  Labeller labeller(model, dt);
  for (const auto& w : clip.windows) {
    const auto& l = labeller.label(w.output());
    if (l.raw < 0) continue;
    if (out.raw.empty()) out.first_frame = w.frame;
    out.raw.push_back(l.raw);
    out.smoothed.push_back(l.smoothed);
    out.confidence.push_back(l.confidence);
    out.labelled_s += dt;
  }
  return out;
}

}  // namespace kinespec::learn
