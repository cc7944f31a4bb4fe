#include "training.hpp"

#include <cmath>
#include <map>
#include <stdexcept>

namespace kinespec::stream {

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
    if (!o.update) continue;
    ClipWindow w;
    w.frame = f;
    w.fill = o.fill;
    w.mean_speed = o.mean_speed;
    w.posture_spread = o.posture_spread;
    w.features = o.features;
    w.embedding.assign(o.embedding.begin(), o.embedding.end());
    out.push_back(std::move(w));
  }
  return out;
}

bool is_training_window(const ClipWindow& w, const PipelineSettings& s, double still_speed,
                        double still_spread) noexcept {
  return full_enough(w.fill, s.min_fill) &&
         !is_still(w.mean_speed, w.posture_spread, w.features, still_speed, still_spread);
}

Model train_model(const std::vector<LabelledWindows>& clips, const TrainOptions& o) {
  std::vector<const LabelledWindows*> all;
  for (const auto& c : clips) all.push_back(&c);
  return train_model(all, o);
}

Model train_model(const std::vector<const LabelledWindows*>& clips, const TrainOptions& o) {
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

  std::vector<int> labels, groups;
  labels.reserve(rows);
  groups.reserve(rows);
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
      used = true;
    }
    if (used) m.clips.push_back(clips[ci]->name);
  }
  static_cast<ModelOptions&>(m) = o;
  // (q1, qc) per category: the mean of its clips' mean points
  std::vector<std::array<double, 3>> sum(names.size(), {0, 0, 0});
  for (const auto* c : clips) {
    double q1 = 0, qc = 0, n = 0;
    for (const auto& w : c->windows)
      if (is_training_window(w, o.settings, o.still_speed, o.still_spread)) {
        q1 += w.features.q1;
        qc += w.features.qc;
        ++n;
      }
    if (n == 0) continue;
    auto& s = sum[std::size_t(cat_index.at(c->category))];
    s[0] += q1 / n;
    s[1] += qc / n;
    s[2] += 1;
  }
  for (const auto& s : sum) m.feature_centroids.push_back({s[0] / s[2], s[1] / s[2]});
  m.classifier = dsp::EmbeddingClassifier::train(std::move(x), labels, groups, names,
                                                 {indices, o.lda, o.shrinkage, o.false_unknown});
  return m;
}

ClipLabels label_clip(const Model& model, const LabelledWindows& clip) {
  ClipLabels out;
  const double dt = double(model.settings.hop_frames) / clip.rate_hz;
  Labeller labeller(model, dt);
  for (const auto& w : clip.windows) {
    const auto& l = labeller.label(w.output(), model.settings.min_fill);
    if (l.raw < 0) continue;
    if (out.raw.empty()) out.first_frame = w.frame;
    out.raw.push_back(l.raw);
    out.smoothed.push_back(l.smoothed);
    out.confidence.push_back(l.confidence);
    out.labelled_s += dt;
  }
  return out;
}

}  // namespace kinespec::stream
