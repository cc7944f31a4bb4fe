#include "embedding.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <optional>
#include <stdexcept>

namespace kinespec::dsp {

namespace {
constexpr std::array<std::string_view, kEmbeddingParts> kNames = {
    "features",    "posture_mean", "posture_std",   "joint_speed", "segment_dirs",
    "travel",      "travel_dir",   "travel_spread", "speed_shape", "accel_shape",
    "swing_shape", "travel_pace",  "twist",         "tilt_swing"};

// 0.5 ln(max(ms, 1e-12)) of n mean squares, less their mean: the shape of a level profile
void log_rms_shape(const double* ms, std::size_t n, double* out) noexcept {
  double sum = 0;
  for (std::size_t j = 0; j < n; ++j) sum += out[j] = 0.5 * std::log(std::max(ms[j], 1e-12));
  for (std::size_t j = 0; j < n; ++j) out[j] -= sum / double(n);
}
}  // namespace

void segment_directions(std::span<const double> coords, std::span<double> out) noexcept {
  for (std::size_t s = 0; s < kSegments; ++s) {
    const auto [from, to] = kSegmentJoints[s];
    double d[3], n2 = 0;
    for (std::size_t a = 0; a < 3; ++a) {
      const double p0 = from < 0 ? 0.0 : coords[3 * std::size_t(from) + a];
      d[a] = coords[3 * std::size_t(to) + a] - p0;
      n2 += d[a] * d[a];
    }
    const double inv = n2 > 0 ? 1.0 / std::sqrt(n2) : 0.0;
    for (std::size_t a = 0; a < 3; ++a) out[3 * s + a] = d[a] * inv;
  }
}

std::string_view to_string(EmbeddingPart p) noexcept { return kNames[std::size_t(p)]; }

EmbeddingPart parse_embedding_part(std::string_view s) {
  for (std::size_t i = 0; i < kNames.size(); ++i)
    if (s == kNames[i]) return EmbeddingPart(i);
  std::string choices;
  for (const auto n : kNames) choices += (choices.empty() ? "" : ", ") + std::string(n);
  throw std::invalid_argument("embedding part '" + std::string(s) + "' is not one of " + choices);
}

namespace {
// The comma-separated items of `list` ("" is one empty item).
std::vector<std::string_view> items_of(std::string_view list) {
  std::vector<std::string_view> items;
  for (std::size_t start = 0; start <= list.size();) {
    const std::size_t end = std::min(list.find(',', start), list.size());
    items.push_back(list.substr(start, end - start));
    start = end + 1;
  }
  return items;
}
}  // namespace

std::vector<EmbeddingPart> parse_embedding_parts(std::string_view list) {
  std::vector<EmbeddingPart> parts;
  for (const std::string_view item : items_of(list)) {
    const auto p = parse_embedding_part(item);
    if (std::find(parts.begin(), parts.end(), p) != parts.end())
      throw std::invalid_argument("embedding part '" + std::string(to_string(p)) +
                                  "' is listed twice");
    parts.push_back(p);
  }
  return parts;
}

std::string to_string(const std::vector<EmbeddingPart>& parts) {
  std::string s;
  for (const auto p : parts) {
    if (!s.empty()) s += ',';
    s += to_string(p);
  }
  return s;
}

std::vector<PartWeight> parse_part_weights(std::string_view list) {
  std::vector<PartWeight> out;
  if (list.empty()) return out;
  for (const std::string_view item : items_of(list)) {
    const std::size_t eq = item.find('=');
    if (eq == std::string_view::npos)
      throw std::invalid_argument("part weight '" + std::string(item) +
                                  "' is not PART=WEIGHT (e.g. swing_shape=0.4)");
    const EmbeddingPart p = parse_embedding_part(item.substr(0, eq));
    const std::string value(item.substr(eq + 1));
    char* rest = nullptr;
    const double w = std::strtod(value.c_str(), &rest);
    if (value.empty() || *rest != '\0' || !(w > 0) || !std::isfinite(w))
      throw std::invalid_argument("the weight of '" + std::string(to_string(p)) + "' is '" + value +
                                  "'; expected a number > 0");
    for (const auto& pw : out)
      if (pw.part == p)
        throw std::invalid_argument("part '" + std::string(to_string(p)) + "' is weighted twice");
    out.push_back({p, w});
  }
  return out;
}

std::optional<EmbeddingPart> unheld_weight(const std::vector<EmbeddingPart>& parts,
                                           const std::vector<PartWeight>& weights) {
  for (const auto& w : weights)
    if (std::find(parts.begin(), parts.end(), w.part) == parts.end()) return w.part;
  return std::nullopt;
}

std::string to_string(const std::vector<PartWeight>& weights) {
  std::string s;
  for (const auto& [p, w] : weights) {
    if (!s.empty()) s += ',';
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.10g", w);
    s.append(to_string(p)).append("=").append(buf);
  }
  return s;
}

PartMask PartMask::of(const std::vector<EmbeddingPart>& parts) noexcept {
  PartMask m;
  m.on.fill(false);
  for (const auto p : parts) m.on[std::size_t(p)] = true;
  return m;
}

bool PartMask::travel() const noexcept {
  return (*this)[EmbeddingPart::travel] || (*this)[EmbeddingPart::travel_dir] ||
         (*this)[EmbeddingPart::travel_spread] || (*this)[EmbeddingPart::travel_pace];
}

bool PartMask::segments() const noexcept {
  return (*this)[EmbeddingPart::segment_dirs] || (*this)[EmbeddingPart::swing_shape] ||
         (*this)[EmbeddingPart::twist] || (*this)[EmbeddingPart::tilt_swing];
}

std::size_t PartMask::sample_dims() const noexcept {
  return (*this)[EmbeddingPart::accel_shape] ? kPostureSampleDims
         : segments()                        ? kAccelSampleOffset
         : travel()                          ? kSegmentSampleOffset
                                             : kTravelSampleOffset;
}

void window_embedding(double q1, double qc, std::span<const double> mean,
                      std::span<const double> variance, const PartMask& mask,
                      std::span<double> out) noexcept {
  out[0] = q1;
  out[1] = qc;
  if (mask[EmbeddingPart::posture_mean])
    std::copy(mean.begin(), mean.begin() + kFeatureChannels,
              out.begin() + std::ptrdiff_t(part_range(EmbeddingPart::posture_mean).offset));
  if (mask[EmbeddingPart::posture_std]) {
    double* s = out.data() + part_range(EmbeddingPart::posture_std).offset;
    for (std::size_t c = 0; c < kFeatureChannels; ++c) s[c] = std::sqrt(variance[c]);
  }
  if (mask[EmbeddingPart::joint_speed]) {
    double* v = out.data() + part_range(EmbeddingPart::joint_speed).offset;
    for (std::size_t j = 0; j < kMajorJoints; ++j)
      v[j] = 0.5 * std::log(std::max(mean[kFeatureChannels + j], 1e-12));
  }
  if (mask[EmbeddingPart::segment_dirs])
    std::copy(mean.begin() + std::ptrdiff_t(kSegmentSampleOffset),
              mean.begin() + std::ptrdiff_t(kSegmentSampleOffset + 3 * kSegments),
              out.begin() + std::ptrdiff_t(part_range(EmbeddingPart::segment_dirs).offset));
  if (mask[EmbeddingPart::twist]) {
    static_assert(kSegmentJoints[kSegments - 1].from == 0 && kSegmentJoints[kSegments - 1].to == 1,
                  "twist reads the shoulder girdle, the last segment");
    constexpr std::size_t girdle = kSegmentSampleOffset + 3 * (kSegments - 1);
    std::copy(mean.begin() + std::ptrdiff_t(girdle), mean.begin() + std::ptrdiff_t(girdle + 3),
              out.begin() + std::ptrdiff_t(part_range(EmbeddingPart::twist).offset));
  }
  if (mask[EmbeddingPart::tilt_swing])
    out[part_range(EmbeddingPart::tilt_swing).offset] = std::sqrt(variance[kTiltSampleOffset]);
  if (mask[EmbeddingPart::travel])
    std::copy(mean.begin() + std::ptrdiff_t(kTravelSampleOffset),
              mean.begin() + std::ptrdiff_t(kTravelSampleOffset + kTravelDims),
              out.begin() + std::ptrdiff_t(part_range(EmbeddingPart::travel).offset));
  if (mask[EmbeddingPart::travel_dir] || mask[EmbeddingPart::travel_pace]) {
    const double* v = mean.data() + kTravelSampleOffset;
    const double pace = std::max(std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]), 0.05);
    if (mask[EmbeddingPart::travel_dir]) {
      double* t = out.data() + part_range(EmbeddingPart::travel_dir).offset;
      for (std::size_t a = 0; a < kTravelDims; ++a) t[a] = v[a] / pace;
    }
    if (mask[EmbeddingPart::travel_pace])
      out[part_range(EmbeddingPart::travel_pace).offset] = std::log(pace);
  }
  if (mask[EmbeddingPart::travel_spread]) {
    double* t = out.data() + part_range(EmbeddingPart::travel_spread).offset;
    for (std::size_t a = 0; a < kTravelDims; ++a)
      t[a] = std::sqrt(variance[kTravelSampleOffset + a]);
  }
  if (mask[EmbeddingPart::speed_shape])
    log_rms_shape(mean.data() + kFeatureChannels, kMajorJoints,
                  out.data() + part_range(EmbeddingPart::speed_shape).offset);
  if (mask[EmbeddingPart::accel_shape])
    log_rms_shape(mean.data() + kAccelSampleOffset, kMajorJoints,
                  out.data() + part_range(EmbeddingPart::accel_shape).offset);
  if (mask[EmbeddingPart::swing_shape]) {
    double* w = out.data() + part_range(EmbeddingPart::swing_shape).offset;
    double ss = 0;
    for (std::size_t i = 0; i < 3 * kSegments; ++i) {
      w[i] = std::sqrt(variance[kSegmentSampleOffset + i]);
      ss += w[i] * w[i];
    }
    const double inv = ss > 0 ? 1.0 / std::sqrt(ss) : 0.0;
    for (std::size_t i = 0; i < 3 * kSegments; ++i) w[i] *= inv;
  }
}

std::vector<double> index_weights(const std::vector<EmbeddingPart>& parts,
                                  const std::vector<PartWeight>& weights) {
  if (weights.empty()) return {};
  if (const auto p = unheld_weight(parts, weights))
    throw std::invalid_argument("part '" + std::string(to_string(*p)) +
                                "' is weighted but not in the embedding");
  std::vector<double> out;
  for (const auto p : parts) {
    const auto w = std::find_if(weights.begin(), weights.end(),
                                [p](const PartWeight& pw) { return pw.part == p; });
    out.insert(out.end(), part_range(p).size, w == weights.end() ? 1.0 : w->weight);
  }
  return out;
}

std::vector<int> embedding_indices(const std::vector<EmbeddingPart>& parts) {
  std::vector<int> idx;
  for (const auto p : parts) {
    const auto r = part_range(p);
    for (std::size_t i = 0; i < r.size; ++i) idx.push_back(int(r.offset + i));
  }
  return idx;
}

}  // namespace kinespec::dsp
