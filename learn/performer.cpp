#include "performer.hpp"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace kinespec::learn {

using namespace kinespec::stream;  // (the wire, its value types, files)

std::optional<mocap::ResolvedProfile> profile_for(const StreamInfo& info) {
  if (info.profile_joints.size() == mocap::kProfileRoles) {
    std::array<int, mocap::kProfileRoles> j;
    std::copy(info.profile_joints.begin(), info.profile_joints.end(), j.begin());
    return mocap::resolved_of(info.skeleton_profile.empty() ? "sender" : info.skeleton_profile, j);
  }
  for (const auto& p : mocap::builtin_profiles())
    if (p.name == info.skeleton_profile)
      if (auto r = mocap::resolve(p, info.joint_names)) return r;
  try {
    return mocap::detect_profile(info.joint_names, info.parents);
  } catch (const std::exception&) {
    return std::nullopt;
  }
}

std::shared_ptr<dsp::SpectrumAnalyzer> AnalyzerCache::get(std::size_t window, double dt_s) {
  ++clock_;
  for (auto& e : entries_)
    if (e.window == window && e.dt_s == dt_s) {
      e.used = clock_;
      return e.analyzer;
    }
  auto a = std::make_shared<dsp::SpectrumAnalyzer>(window, dt_s, weights_);
  if (entries_.size() >= capacity_) {
    auto oldest = std::min_element(entries_.begin(), entries_.end(),
                                   [](const Entry& x, const Entry& y) { return x.used < y.used; });
    *oldest = {window, dt_s, a, clock_};
  } else {
    entries_.push_back({window, dt_s, a, clock_});
  }
  return a;
}

PerformerPipeline::PerformerPipeline(const PipelineSettings& s, double rate_hz, double body_height,
                                     const mocap::ResolvedProfile& profile, dsp::PartMask parts,
                                     int up_axis)
    : settings_(s),
      parts_(parts),
      dt_s_(1.0 / rate_hz),
      height_(body_height),
      profile_(profile),
      filter_(dsp::design({s.filter, s.order, s.cutoff_hz, rate_hz, s.ripple_db}),
              dsp::kFeatureChannels),
      window_(s.window_frames(rate_hz)),
      // the pelvis velocity, the segment directions and the accelerations only where the model
      // reads them: 64 sums a frame without any (the default model), up to 123 with all
      posture_(parts.sample_dims(), window_),
      up_axis_(up_axis) {
  s.validate();
  if (up_axis < 0 || up_axis > 2)
    throw std::invalid_argument("up_axis = " + std::to_string(up_axis) + " is none of 0, 1, 2");
  if (!(body_height > 0))
    throw std::invalid_argument("body_height = " + std::to_string(body_height) + " must be > 0");
  raw_.assign(dsp::kFeatureChannels, 0.0);
  prev_raw_ = raw_;
  tmp_ = raw_;
  filtered_ = raw_;
  prev_filtered_ = raw_;
  prev_step_ = raw_;
  ring_.assign(2 * window_, 0.0);
  sample_.assign(posture_.dims(), 0.0);
  embedding_.assign(dsp::kEmbeddingDims, 0.0);
  stat_mean_.assign(dsp::kPostureSampleDims, 0.0);
  stat_var_.assign(dsp::kPostureSampleDims, 0.0);
}

Proportions skeleton_proportions(std::span<const float> world,
                                 const mocap::ResolvedProfile& profile,
                                 double body_height) noexcept {
  auto point = [&](int major) {
    const std::size_t k =
        3 * std::size_t(major < 0 ? profile.pelvis : profile.major[std::size_t(major)]);
    return Eigen::Vector3d(world[k], world[k + 1], world[k + 2]);
  };
  Proportions out{};
  for (std::size_t s = 0; s < dsp::kSegments; ++s) {
    const auto [from, to] = dsp::kSegmentJoints[s];
    out[s] = (point(to) - point(from)).norm() / body_height;
  }
  return out;
}

void PerformerPipeline::reset() noexcept {
  filter_.reset();
  head_ = count_ = 0;
  speed_sum_ = 0;
  posture_.reset();
  have_prev_ = have_step_ = false;
  since_update_ = 0;
}

void PerformerPipeline::feed(std::span<const double> raw) noexcept {
  filter_.process(raw, filtered_);
  if (have_prev_) {
    double s = 0;
    const double inv_dt2 = 1.0 / (dt_s_ * dt_s_);
    for (std::size_t j = 0; j < dsp::kMajorJoints; ++j) {
      double sj = 0;
      for (std::size_t c = 3 * j; c < 3 * j + 3; ++c) {
        const double d = filtered_[c] - prev_filtered_[c];
        sj += d * d;
        sample_[c] = filtered_[c];
      }
      sample_[dsp::kFeatureChannels + j] = sj * inv_dt2;
      s += sj;
    }
    if (parts_.segments()) {
      dsp::segment_directions(filtered_, std::span<double>(sample_).subspan(
                                             dsp::kSegmentSampleOffset, 3 * dsp::kSegments));
      // the trunk's unit direction along the world's up axis (both in the pelvis frame)
      sample_[dsp::kTiltSampleOffset] = up_.dot(Eigen::Map<const Eigen::Vector3d>(
          sample_.data() + dsp::kSegmentSampleOffset + 3 * dsp::kTrunkSegment));
    }
    if (parts_[dsp::EmbeddingPart::accel_shape]) sample_accelerations();
    if (parts_.travel())
      std::copy(travel_.begin(), travel_.end(),
                sample_.begin() + std::ptrdiff_t(dsp::kTravelSampleOffset));
    posture_.push(sample_);
    const double v = std::sqrt(s) / dt_s_;
    if (count_ == window_)
      speed_sum_ -= ring_[head_];
    else
      ++count_;
    ring_[head_] = v;
    ring_[head_ + window_] = v;
    speed_sum_ += v;
    head_ = (head_ + 1) % window_;
  }
  prev_filtered_.swap(filtered_);
  have_prev_ = true;
}

void PerformerPipeline::sample_accelerations() noexcept {
  // the second difference of the filtered coordinates: 0 at the first step of the stream
  const double inv_dt4 = 1.0 / (dt_s_ * dt_s_ * dt_s_ * dt_s_);
  for (std::size_t j = 0; j < dsp::kMajorJoints; ++j) {
    double aj = 0;
    for (std::size_t c = 3 * j; c < 3 * j + 3; ++c) {
      const double step = filtered_[c] - prev_filtered_[c];
      const double dd = have_step_ ? step - prev_step_[c] : 0.0;
      aj += dd * dd;
      prev_step_[c] = step;
    }
    sample_[dsp::kAccelSampleOffset + j] = aj * inv_dt4;
  }
  have_step_ = true;
}

PipelineOutput PerformerPipeline::push(std::span<const float> world, const float* quat,
                                       unsigned missing, dsp::SpectrumAnalyzer& analyzer) noexcept {
  const auto& pj = profile_;
  auto point = [&](int j) {
    const std::size_t k = 3 * std::size_t(j);
    return Eigen::Vector3d(world[k], world[k + 1], world[k + 2]);
  };
  const Eigen::Vector3d origin = point(pj.pelvis);
  const Eigen::Matrix3d r =
      quat
          ? Eigen::Quaterniond(quat[0], quat[1], quat[2], quat[3]).normalized().toRotationMatrix()
          : dsp::pelvis_frame_from_points(point(pj.left_hip), point(pj.right_hip), point(pj.spine));
  dsp::to_pelvis_frame(world, pj.major, r, origin, height_, raw_);
  if (parts_.segments()) up_ = r.row(up_axis_).transpose();  // R^T e_up
  if (parts_.travel()) {
    // the pelvis's velocity since the last frame in this frame's pelvis axes, body heights per
    // second; frames bridged over a gap share the gap's displacement
    const Eigen::Vector3d v = have_prev_ ? Eigen::Vector3d(r.transpose() * (origin - prev_origin_) /
                                                           (height_ * dt_s_ * double(missing + 1)))
                                         : Eigen::Vector3d::Zero();
    for (std::size_t a = 0; a < dsp::kTravelDims; ++a) travel_[a] = v[Eigen::Index(a)];
    prev_origin_ = origin;
  }

  if (missing > 0 && have_prev_) {
    for (unsigned k = 1; k <= missing; ++k) {
      const double a = double(k) / double(missing + 1);
      for (std::size_t c = 0; c < dsp::kFeatureChannels; ++c)
        tmp_[c] = (1 - a) * prev_raw_[c] + a * raw_[c];
      feed(tmp_);
    }
    bridged_ += missing;
  }
  feed(raw_);
  prev_raw_.swap(raw_);

  PipelineOutput out;
  out.window_frames = count_;
  out.fill = double(count_) / double(window_);
  out.mean_speed = count_ ? speed_sum_ / double(count_) : 0.0;
  if (++since_update_ >= settings_.hop_frames && count_ >= 3) {
    since_update_ = 0;
    // the window: the last count_ speeds, contiguous thanks to the mirror
    const std::size_t start = (head_ + window_ - count_) % window_;
    out.features = analyzer.features(std::span<const double>(ring_.data() + start, count_));
    out.update = true;
    posture_.compute(std::span<double>(stat_mean_).first(posture_.dims()),
                     std::span<double>(stat_var_).first(posture_.dims()));
    double var = 0;
    for (std::size_t c = 0; c < dsp::kFeatureChannels; ++c) var += stat_var_[c];
    out.posture_spread = std::sqrt(var / double(dsp::kFeatureChannels));
    dsp::window_embedding(out.features.q1, out.features.qc, stat_mean_, stat_var_, parts_,
                          embedding_);
    out.embedding = embedding_;
  }
  return out;
}

}  // namespace kinespec::learn
