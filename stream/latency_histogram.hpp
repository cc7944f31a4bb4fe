#pragma once
/// \file latency_histogram.hpp
/// Latencies in whole microseconds, counted in one bucket per microsecond: recording one is an
/// increment, and the percentiles of a second's worth (60000 and more at full load) cost a scan
/// of the buckets in use instead of sorting the values, with the same result. Exact up to
/// kMaxUs; larger values are counted as kMaxUs (the percentiles saturate there) while max()
/// stays exact.

#include <cstdint>
#include <memory>

namespace kinespec::stream {

class LatencyHistogram {
 public:
  static constexpr std::uint32_t kMaxUs = (1u << 20) - 1;  ///< ~1.05 s

  LatencyHistogram() : counts_(new std::uint32_t[kMaxUs + 1]()) {}

  void add(std::uint64_t us) noexcept {
    const std::uint32_t b = us > kMaxUs ? kMaxUs : std::uint32_t(us);
    ++counts_[b];
    if (b > top_) top_ = b;
    if (us > max_) max_ = us;
    ++n_;
  }
  [[nodiscard]] std::uint64_t count() const noexcept { return n_; }
  [[nodiscard]] std::uint64_t max() const noexcept { return max_; }

  /// The value at index min(n - 1, floor(p n)) of the sorted values (p in [0, 1]); 0 if empty.
  [[nodiscard]] std::uint32_t percentile(double p) const noexcept {
    if (n_ == 0) return 0;
    std::uint64_t k = std::uint64_t(p * double(n_));
    if (k > n_ - 1) k = n_ - 1;
    std::uint64_t seen = 0;
    for (std::uint32_t b = 0; b <= top_; ++b) {
      seen += counts_[b];
      if (seen > k) return b;
    }
    return top_;
  }

  /// Forgets every value (clears only the buckets that were used).
  void clear() noexcept {
    if (n_)
      for (std::uint32_t b = 0; b <= top_; ++b) counts_[b] = 0;
    top_ = 0;
    max_ = 0;
    n_ = 0;
  }

 private:
  std::unique_ptr<std::uint32_t[]> counts_;
  std::uint32_t top_ = 0;
  std::uint64_t max_ = 0, n_ = 0;
};

}  // namespace kinespec::stream
