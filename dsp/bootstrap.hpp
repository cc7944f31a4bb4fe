#pragma once
/// \file bootstrap.hpp
/// Percentile bootstrap intervals over labelled samples (the study's uncertainty over clips).

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <span>

namespace kinespec::dsp {

struct Interval {
  double lo = NAN, hi = NAN;
};

/// The percentile bootstrap interval (Efron & Tibshirani 1993, ch. 13) of `statistic` at
/// `level` (e.g. 0.95): `resamples` times, rows are drawn with replacement within each label
/// (every label keeps its count of rows, so every category stays present), the statistic is
/// computed on the drawn rows, and the interval is the (1 - level)/2 and (1 + level)/2
/// quantiles of the results (linear interpolation between order statistics, numpy's default).
/// Non-finite results are left out; NaN bounds if none is finite. Deterministic for a `seed`.
/// Throws std::invalid_argument for labels < 0, resamples < 1 or level outside (0, 1).
[[nodiscard]] Interval stratified_bootstrap(
    std::span<const int> labels,
    const std::function<double(std::span<const std::size_t> rows)>& statistic, int resamples = 1000,
    double level = 0.95, std::uint64_t seed = 1);

/// The q-quantile (0..1) of `sorted` (ascending, not empty) by linear interpolation.
[[nodiscard]] double quantile_sorted(std::span<const double> sorted, double q);

}  // namespace kinespec::dsp
