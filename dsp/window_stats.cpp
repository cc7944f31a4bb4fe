#include "window_stats.hpp"

#include <algorithm>
#include <stdexcept>
#include <string>

#include "simd.hpp"

namespace kinespec::dsp {
namespace {
// The loops of push() and compute() over the dimensions (64 or 122 a frame), built for AVX-512,
// AVX2 and baseline x86-64 (KINESPEC_CLONES): each element on its own.
KINESPEC_CLONES void add_sample(const double* sample, double* __restrict s, double* __restrict q,
                                std::size_t dims) noexcept {
  for (std::size_t d = 0; d < dims; ++d) {
    s[d] += sample[d];
    q[d] += sample[d] * sample[d];
  }
}

KINESPEC_CLONES void window_moments(const double* p, const double* total, const double* oldest,
                                    double* __restrict mean, double* __restrict variance,
                                    std::size_t dims, std::size_t n) noexcept {
  const double inv = 1.0 / double(n);
  for (std::size_t d = 0; d < dims; ++d) {
    const double m = (p[d] + total[d] - (oldest ? oldest[d] : 0.0)) * inv;
    const double v = p[dims + d] + total[dims + d] - (oldest ? oldest[dims + d] : 0.0);
    mean[d] = m;
    variance[d] = std::max(0.0, v * inv - m * m);
  }
}
}  // namespace

WindowStats::WindowStats(std::size_t dims, std::size_t window, std::size_t blocks)
    : dims_(dims), window_(window) {
  if (dims == 0) throw std::invalid_argument("WindowStats: dims must be >= 1");
  if (window == 0) throw std::invalid_argument("WindowStats: window must be >= 1");
  if (blocks == 0) throw std::invalid_argument("WindowStats: blocks must be >= 1");
  blocks_ = std::min(blocks, window);
  block_ = (window + blocks_ - 1) / blocks_;
  blocks_ = window / block_;  // complete blocks that fit in the window
  sums_.assign((blocks_ + 2) * 2 * dims, 0.0);
}

void WindowStats::reset() noexcept {
  head_ = complete_ = partial_ = 0;
  std::fill(sums_.begin(), sums_.end(), 0.0);
}

void WindowStats::push(std::span<const double> sample) noexcept {
  double* s = sums_.data() + blocks_ * 2 * dims_;  // the partial block
  add_sample(sample.data(), s, s + dims_, dims_);
  if (++partial_ < block_) return;
  // the block is complete: into the ring (over the oldest) and the total, a new partial block
  double* slot = sums_.data() + head_ * 2 * dims_;
  double* total = s + 2 * dims_;
  head_ = (head_ + 1) % blocks_;
  if (head_ == 0) {  // the ring wraps: the total afresh from the blocks it holds
    std::copy(s, s + 2 * dims_, slot);
    std::fill(total, total + 2 * dims_, 0.0);
    for (std::size_t k = 0; k < blocks_; ++k)
      for (std::size_t i = 0; i < 2 * dims_; ++i) total[i] += sums_[k * 2 * dims_ + i];
  } else {
    const bool evict = complete_ == blocks_;
    for (std::size_t i = 0; i < 2 * dims_; ++i) {
      total[i] += s[i] - (evict ? slot[i] : 0.0);
      slot[i] = s[i];
    }
  }
  std::fill(s, s + 2 * dims_, 0.0);
  complete_ = std::min(complete_ + 1, blocks_);
  partial_ = 0;
}

std::size_t WindowStats::count() const noexcept {
  // the partial block and the latest complete blocks that fit beside it in the window
  const std::size_t fit = std::min(complete_, (window_ - partial_) / block_);
  return partial_ + fit * block_;
}

void WindowStats::compute(std::span<double> mean, std::span<double> variance) const noexcept {
  const std::size_t n = count();
  if (n == 0) {
    std::fill(mean.begin(), mean.end(), 0.0);
    std::fill(variance.begin(), variance.end(), 0.0);
    return;
  }
  const std::size_t fit = (n - partial_) / block_;
  const double* p = sums_.data() + blocks_ * 2 * dims_;  // partial, then the total
  const double* total = p + 2 * dims_;
  // the total of the complete blocks, less the oldest when it does not fit beside the partial
  const double* oldest = fit < complete_ ? sums_.data() + head_ * 2 * dims_ : nullptr;
  if (complete_ < blocks_) oldest = nullptr;  // nothing evicted yet: fit == complete_
  window_moments(p, total, oldest, mean.data(), variance.data(), dims_, n);
}

}  // namespace kinespec::dsp
