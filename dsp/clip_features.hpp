#pragma once
/// \file clip_features.hpp
/// The offline pipeline of METHOD.md on one clip of feature channels (already in the pelvis
/// frame and height-normalised): low-pass every channel, motion speed, stationary trimming,
/// PSD, q1 and qc.

#include <cstddef>
#include <span>
#include <vector>

#include "motion.hpp"
#include "offline_filter.hpp"
#include "spectrum.hpp"

namespace kinespec::dsp {

struct ClipSpectrum {
  std::vector<double> speed;      ///< v(n) of the whole clip (after filtering)
  IndexRange used;                ///< the part of `speed` kept by trimming
  std::vector<double> psd;        ///< P(m) of the used part
  std::vector<double> curvature;  ///< curvature density of psd (see spectrum.hpp)
  double df_hz = 0;
  std::size_t n_zp = 0;
  /// q1, qc with the given weights, from the stored spectrum (weights only re-weight it).
  [[nodiscard]] Features features(FeatureWeights w) const;
};

/// `channels` is frames x kFeatureChannels (row-major). Throws std::invalid_argument if there
/// are fewer than 3 frames, a value is not finite, or the filter spec is invalid at this rate.
/// With trim = false the whole speed series is used.
[[nodiscard]] ClipSpectrum clip_spectrum(std::span<const double> channels,
                                         std::size_t channel_count, double rate_hz,
                                         const OfflineFilterSpec& filter, bool trim = true);

/// The same from channels that are already filtered (frames x channel_count, row-major).
[[nodiscard]] ClipSpectrum spectrum_of_filtered(std::span<const double> filtered,
                                                std::size_t channel_count, double rate_hz,
                                                bool trim = true);

}  // namespace kinespec::dsp
