#pragma once
// Helpers of the node and shard tests: the CMU clips, small models, and a clip's frames and
// description as a sender puts them on the wire. KINESPEC_CMU_DIR overrides ../shared/cmu.
#include <array>
#include <cstdlib>
#include <string>
#include <vector>

#include "mocap/feature_input.hpp"
#include "learn/model.hpp"
#include "stream/replay.hpp"
#include "stream/wire.hpp"

namespace kinespec::test {
namespace ks = kinespec::stream;
namespace kl = kinespec::learn;
namespace km = kinespec::mocap;
namespace kd = kinespec::dsp;
namespace wire = kinespec::wire;

inline std::string bandai(const std::string& name) {  // KINESPEC_BANDAI_DIR overrides
  const char* env = std::getenv("KINESPEC_BANDAI_DIR");
  return std::string(env ? env : KINESPEC_DEFAULT_BANDAI_DIR) + "/data/" + name;
}
inline std::string cmu(const std::string& rel) {
  const char* env = std::getenv("KINESPEC_CMU_DIR");
  return std::string(env ? env : KINESPEC_DEFAULT_CMU_DIR) + "/" + rel;
}

/// A model in the (q1, qc) plane: nearest centroid of the unscaled features, no smoothing.
inline kl::Model plane_model(const kl::PipelineSettings& s, std::vector<std::string> names,
                             const std::vector<std::array<double, 2>>& centroids, double spread) {
  kl::Model m;
  m.settings = s;
  m.parts = {kd::EmbeddingPart::features};
  m.lda = false;
  auto& k = m.classifier;
  k.names = std::move(names);
  k.indices = kd::embedding_indices(m.parts);
  k.mean = Eigen::Vector2d::Zero();
  k.scale = Eigen::Vector2d::Ones();
  k.projection = Eigen::Matrix2d::Identity();
  k.centroids.resize(Eigen::Index(centroids.size()), 2);
  for (std::size_t i = 0; i < centroids.size(); ++i)
    k.centroids.row(Eigen::Index(i)) << centroids[i][0], centroids[i][1];
  k.spreads = Eigen::VectorXd::Constant(Eigen::Index(centroids.size()), spread);
  k.counts.assign(centroids.size(), 10);
  k.within_var = spread * spread / 2;  // pooled spread sqrt(within_var * 2) = spread
  k.validate(kd::kEmbeddingDims);
  m.smoothing.time_constant_s = 0;
  m.smoothing.hold_s = 0;
  m.smoothing.lead = 0;
  m.still_spread = 0;
  return m;
}

inline kl::Model test_model(const kl::PipelineSettings& s) {
  kl::Model m = plane_model(s, {"slow", "fast"}, {{0.0, 0.0}, {3.0, 3.0}}, 1.0);
  m.unknown_factor = 1000;  // nothing is 'unknown' unless a test wants it
  m.still_speed = 0.0;
  return m;
}

/// Frames of a clip as replay sends them: world positions and root quaternion, floats.
struct SentClip {
  ks::StreamInfo info;
  std::vector<std::vector<float>> positions;
  std::vector<std::array<float, 4>> quats;
  km::ResolvedProfile profile;
};

inline SentClip sent_clip(const std::string& path, const std::string& id, std::uint32_t session) {
  const auto lc = km::load_clip(path);
  SentClip s{ks::describe_clip(lc, id, session), {}, {}, lc.profile};
  km::Pose pose;
  std::vector<float> xyz;
  std::array<float, 4> q{};
  for (std::size_t f = 0; f < lc.clip.frames; ++f) {
    km::world_frame(lc, f, pose, xyz, q);
    s.positions.push_back(xyz);
    s.quats.push_back(q);
  }
  return s;
}

inline wire::Envelope description(const ks::StreamInfo& info) {
  wire::Envelope e;
  ks::to_wire(info, e.mutable_description());
  return e;
}

inline wire::Envelope frame(const SentClip& c, std::size_t f, std::uint64_t seq, bool quat = true) {
  ks::FrameData d;
  d.stream_id = c.info.stream_id;
  d.session = c.info.session;
  d.sequence = seq;
  d.capture_time_ns = ks::now_ns();
  d.positions = c.positions[f];
  if (quat) d.root_orientation = c.quats[f];
  wire::Envelope e;
  ks::to_wire(d, e.mutable_frame());
  return e;
}

}  // namespace kinespec::test
