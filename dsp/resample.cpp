#include "resample.hpp"

#include <cmath>
#include <stdexcept>

#include "offline_filter.hpp"

namespace kinespec::dsp {

std::vector<double> resample_columns(std::span<const double> frames, std::size_t channels,
                                     double from_hz, double to_hz) {
  if (!(from_hz > 0) || !(to_hz > 0)) throw std::invalid_argument("resample: rates must be > 0");
  if (channels == 0 || frames.size() % channels != 0)
    throw std::invalid_argument("resample: not whole frames");
  const std::size_t n = frames.size() / channels;
  if (n < 2) throw std::invalid_argument("resample: fewer than 2 frames");
  if (to_hz == from_hz) return {frames.begin(), frames.end()};
  std::vector<double> src(frames.begin(), frames.end());
  if (to_hz < from_hz) {
    OfflineFilterSpec lp{FilterFamily::butterworth, FilterApplication::zero_phase, 4, 0.4 * to_hz,
                         0.5};
    src = OfflineFilter(lp, from_hz).apply_columns(src, channels);
  }
  const auto m = static_cast<std::size_t>(std::floor(double(n - 1) * to_hz / from_hz + 1e-9)) + 1;
  std::vector<double> out(m * channels);
  for (std::size_t k = 0; k < m; ++k) {
    const double t = double(k) * from_hz / to_hz;  // in source frames
    const auto i = std::min(static_cast<std::size_t>(t), n - 2);
    const double a = t - double(i);
    for (std::size_t c = 0; c < channels; ++c)
      out[k * channels + c] = (1 - a) * src[i * channels + c] + a * src[(i + 1) * channels + c];
  }
  return out;
}

}  // namespace kinespec::dsp
