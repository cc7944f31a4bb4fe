#include "clip_features.hpp"

#include <cmath>
#include <stdexcept>
#include <string>

namespace kinespec::dsp {

Features ClipSpectrum::features(FeatureWeights w) const {
  return {weighted_log_integral(psd, df_hz, w.k1), weighted_log_integral(curvature, df_hz, w.k2)};
}

ClipSpectrum clip_spectrum(std::span<const double> channels, std::size_t channel_count,
                           double rate_hz, const OfflineFilterSpec& filter, bool trim) {
  if (channel_count == 0 || channels.size() % channel_count != 0)
    throw std::invalid_argument("clip_spectrum: values are not whole frames");
  const std::size_t frames = channels.size() / channel_count;
  if (frames < 3) {
    throw std::invalid_argument("clip_spectrum: " + std::to_string(frames) + " frames, need >= 3");
  }
  for (double x : channels)
    if (!std::isfinite(x)) throw std::invalid_argument("clip_spectrum: a value is not finite");
  const OfflineFilter f(filter, rate_hz);
  return spectrum_of_filtered(f.apply_columns(channels, channel_count), channel_count, rate_hz,
                              trim);
}

ClipSpectrum spectrum_of_filtered(std::span<const double> filtered, std::size_t channel_count,
                                  double rate_hz, bool trim) {
  ClipSpectrum out;
  out.speed = motion_speed(filtered, channel_count, 1.0 / rate_hz);
  out.used = trim ? stationary_trim(out.speed) : IndexRange{0, out.speed.size()};
  if (out.used.size() < 2) out.used = {0, out.speed.size()};
  const std::span<const double> v(out.speed.data() + out.used.begin, out.used.size());
  SpectrumAnalyzer an(v.size(), 1.0 / rate_hz, {}, /*measure=*/false);
  const auto P = an.psd(v);
  out.psd.assign(P.begin(), P.end());
  out.df_hz = an.df_hz();
  out.n_zp = an.n_zp();
  out.curvature = curvature_density(out.psd, out.df_hz);
  return out;
}

}  // namespace kinespec::dsp
