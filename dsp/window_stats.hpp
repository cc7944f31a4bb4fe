#pragma once
/// \file window_stats.hpp
/// Running statistics of a sliding window of per-frame vectors: the posture part of the label
/// embedding (README, "The label embedding").
///
/// WindowStats keeps the last `window` samples of D values each and their running sums and sums
/// of squares, so a frame costs O(D) whatever the window length. To keep the rounding of the
/// running sums from drifting over hours of streaming, the sums are recomputed exactly from the
/// stored samples once every `window` pushes (amortised O(D) as well).

#include <cstddef>
#include <span>
#include <vector>

namespace kinespec::dsp {

class WindowStats {
 public:
  /// dims >= 1, window >= 1. Throws std::invalid_argument. Allocates the ring here only.
  WindowStats(std::size_t dims, std::size_t window);

  /// Appends one sample (size dims(), values finite: the caller's precondition); the oldest
  /// leaves when the window is full. Never allocates.
  void push(std::span<const double> sample) noexcept;
  /// Empties the window.
  void reset() noexcept;

  [[nodiscard]] std::size_t dims() const noexcept { return dims_; }
  [[nodiscard]] std::size_t count() const noexcept { return count_; }
  [[nodiscard]] std::size_t window() const noexcept { return window_; }

  /// Mean of dimension d over the samples in the window (0 if empty).
  [[nodiscard]] double mean(std::size_t d) const noexcept;
  /// Population variance (divided by count) of dimension d, clamped at 0 (0 if empty).
  [[nodiscard]] double variance(std::size_t d) const noexcept;

 private:
  void resum() noexcept;

  std::size_t dims_, window_;
  std::vector<double> ring_;  // window_ x dims_
  std::vector<double> sum_, sum_sq_;
  std::size_t head_ = 0, count_ = 0, since_resum_ = 0;
};

}  // namespace kinespec::dsp
