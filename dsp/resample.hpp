#pragma once
/// \file resample.hpp
/// Bringing clips to one frame rate (the study's --resample-hz).

#include <cstddef>
#include <span>
#include <vector>

namespace kinespec::dsp {

/// Resamples every column of a frames x `channels` block from `from_hz` to `to_hz`: when
/// downsampling, first a zero-phase Butterworth low-pass (order 8 forward-backward, cut-off
/// 0.4 x to_hz) against aliasing; then linear interpolation at t = n / to_hz for every t within
/// the clip. Returns the new block (frames' = floor((frames - 1) * to_hz / from_hz) + 1).
/// Throws std::invalid_argument on rates <= 0 or fewer than 2 frames.
[[nodiscard]] std::vector<double> resample_columns(std::span<const double> frames,
                                                   std::size_t channels, double from_hz,
                                                   double to_hz);

}  // namespace kinespec::dsp
