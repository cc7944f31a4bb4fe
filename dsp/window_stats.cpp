#include "window_stats.hpp"

#include <algorithm>
#include <stdexcept>
#include <string>

namespace kinespec::dsp {

WindowStats::WindowStats(std::size_t dims, std::size_t window) : dims_(dims), window_(window) {
  if (dims == 0) throw std::invalid_argument("WindowStats: dims must be >= 1");
  if (window == 0) throw std::invalid_argument("WindowStats: window must be >= 1");
  ring_.assign(dims * window, 0.0);
  sum_.assign(dims, 0.0);
  sum_sq_.assign(dims, 0.0);
}

void WindowStats::reset() noexcept {
  head_ = count_ = since_resum_ = 0;
  std::fill(sum_.begin(), sum_.end(), 0.0);
  std::fill(sum_sq_.begin(), sum_sq_.end(), 0.0);
}

void WindowStats::push(std::span<const double> sample) noexcept {
  double* slot = ring_.data() + head_ * dims_;
  const bool full = count_ == window_;
  for (std::size_t d = 0; d < dims_; ++d) {
    const double x = sample[d];
    if (full) {
      sum_[d] -= slot[d];
      sum_sq_[d] -= slot[d] * slot[d];
    }
    sum_[d] += x;
    sum_sq_[d] += x * x;
    slot[d] = x;
  }
  if (!full) ++count_;
  head_ = (head_ + 1) % window_;
  if (++since_resum_ >= window_) resum();
}

void WindowStats::resum() noexcept {
  since_resum_ = 0;
  std::fill(sum_.begin(), sum_.end(), 0.0);
  std::fill(sum_sq_.begin(), sum_sq_.end(), 0.0);
  // the samples in the window are the slots [head_ - count_, head_) modulo window_
  for (std::size_t k = 0; k < count_; ++k) {
    const double* s = ring_.data() + ((head_ + window_ - count_ + k) % window_) * dims_;
    for (std::size_t d = 0; d < dims_; ++d) {
      sum_[d] += s[d];
      sum_sq_[d] += s[d] * s[d];
    }
  }
}

double WindowStats::mean(std::size_t d) const noexcept {
  return count_ ? sum_[d] / double(count_) : 0.0;
}

double WindowStats::variance(std::size_t d) const noexcept {
  if (!count_) return 0.0;
  const double m = sum_[d] / double(count_);
  return std::max(0.0, sum_sq_[d] / double(count_) - m * m);
}

}  // namespace kinespec::dsp
