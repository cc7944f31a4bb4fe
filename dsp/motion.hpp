#pragma once
/// \file motion.hpp
/// Motion speed series and the stationary lead-in/lead-out trimming rule (METHOD.md section 2).

#include <cstddef>
#include <span>
#include <vector>

namespace kinespec::dsp {

/// v(n) = sqrt( sum_c (x_c(n+1) - x_c(n))^2 ) / dt for n = 0..frames-2, where a frame is
/// `values_per_frame` consecutive values of `positions` (row-major: frame, then joint, then axis).
/// Throws std::invalid_argument if values_per_frame == 0, positions.size() is not a multiple of
/// it, there are fewer than 2 frames, dt_s is not finite and > 0, or a value is NaN/Inf (naming
/// the frame and value index).
[[nodiscard]] std::vector<double> motion_speed(std::span<const double> positions,
                                               std::size_t values_per_frame, double dt_s);

/// Half-open index range [begin, end) into a series.
struct IndexRange {
  std::size_t begin = 0;
  std::size_t end = 0;
  [[nodiscard]] std::size_t size() const noexcept { return end - begin; }
  bool operator==(const IndexRange&) const = default;
};

/// The samples from the first to the last one with v(n) > fraction * mean(v) (METHOD.md: 0.75).
/// A series with no sample above the threshold (e.g. all zero) is kept whole. Empty in, empty out.
[[nodiscard]] IndexRange stationary_trim(std::span<const double> v, double fraction = 0.75);

}  // namespace kinespec::dsp
