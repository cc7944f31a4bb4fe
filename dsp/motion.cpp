#include "motion.hpp"

#include <cmath>
#include <numeric>
#include <stdexcept>
#include <string>

namespace kinespec::dsp {

std::vector<double> motion_speed(std::span<const double> positions, std::size_t values_per_frame,
                                 double dt_s) {
  if (values_per_frame == 0) throw std::invalid_argument("motion_speed: values_per_frame = 0");
  if (positions.size() % values_per_frame != 0) {
    throw std::invalid_argument("motion_speed: " + std::to_string(positions.size()) +
                                " values are not a whole number of frames of " +
                                std::to_string(values_per_frame));
  }
  const std::size_t frames = positions.size() / values_per_frame;
  if (frames < 2) {
    throw std::invalid_argument("motion_speed: " + std::to_string(frames) + " frame(s), need >= 2");
  }
  if (!std::isfinite(dt_s) || dt_s <= 0) {
    throw std::invalid_argument("motion_speed: dt_s = " + std::to_string(dt_s) +
                                " must be finite and > 0");
  }
  for (std::size_t i = 0; i < positions.size(); ++i) {
    if (!std::isfinite(positions[i])) {
      throw std::invalid_argument("motion_speed: frame " + std::to_string(i / values_per_frame) +
                                  " value " + std::to_string(i % values_per_frame) +
                                  " is not finite");
    }
  }
  std::vector<double> v(frames - 1);
  for (std::size_t n = 0; n + 1 < frames; ++n) {
    const double* a = positions.data() + n * values_per_frame;
    const double* b = a + values_per_frame;
    double s = 0.0;
    for (std::size_t c = 0; c < values_per_frame; ++c) s += (b[c] - a[c]) * (b[c] - a[c]);
    v[n] = std::sqrt(s) / dt_s;
  }
  return v;
}

IndexRange stationary_trim(std::span<const double> v, double fraction) {
  if (v.empty()) return {};
  const double mean = std::accumulate(v.begin(), v.end(), 0.0) / double(v.size());
  const double threshold = fraction * mean;
  std::size_t first = v.size(), last = 0;
  for (std::size_t i = 0; i < v.size(); ++i) {
    if (v[i] > threshold) {
      if (first == v.size()) first = i;
      last = i;
    }
  }
  if (first == v.size()) return {0, v.size()};
  return {first, last + 1};
}

}  // namespace kinespec::dsp
