#pragma once
/// \file window_stats.hpp
/// Running statistics of a sliding window of per-frame vectors: the posture part of the label
/// embedding (docs/labels.md, "The label embedding").
///
/// The window is kept as block sums: the samples are summed (and their squares) in blocks of
/// B = ceil(window / blocks) samples; the statistics cover the block being filled and as many
/// of the latest complete blocks as fit in `window` samples, i.e. the last window - B + 1 to
/// window samples. A frame costs O(dims), the memory is (blocks + 1) x 2 x dims sums whatever
/// the window length (1 KB a block for 64 values, instead of 123 KB for every sample of 2 s at
/// 120 Hz), and every sum starts from zero with its block, so no rounding accumulates over
/// hours of streaming.

#include <cstddef>
#include <span>
#include <vector>

namespace kinespec::dsp {

class WindowStats {
 public:
  /// dims >= 1, window >= 1, blocks >= 1 (at most window). Throws std::invalid_argument.
  WindowStats(std::size_t dims, std::size_t window, std::size_t blocks = 8);

  /// Appends one sample (size dims(), values finite: the caller's precondition). Never
  /// allocates.
  void push(std::span<const double> sample) noexcept;
  /// Empties the window.
  void reset() noexcept;

  [[nodiscard]] std::size_t dims() const noexcept { return dims_; }
  [[nodiscard]] std::size_t block_size() const noexcept { return block_; }
  /// Samples the statistics cover now.
  [[nodiscard]] std::size_t count() const noexcept;

  /// Mean and population variance (divided by count, clamped at 0) of every dimension over
  /// the samples covered (0 if none). `mean` and `variance` have dims() elements.
  void compute(std::span<double> mean, std::span<double> variance) const noexcept;

 private:
  std::size_t dims_, window_, block_, blocks_;
  // (blocks_ + 2) x 2 x dims_: complete blocks (ring), the partial block, the total of the
  // complete blocks (summed afresh from the ring each time it wraps)
  std::vector<double> sums_;
  std::size_t head_ = 0;      // the ring slot the next complete block goes to
  std::size_t complete_ = 0;  // complete blocks held (<= blocks_)
  std::size_t partial_ = 0;   // samples in the partial block
};

}  // namespace kinespec::dsp
