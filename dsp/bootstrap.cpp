#include "bootstrap.hpp"

#include <algorithm>
#include <random>
#include <stdexcept>
#include <vector>

namespace kinespec::dsp {

double quantile_sorted(std::span<const double> sorted, double q) {
  const double pos = q * double(sorted.size() - 1);
  const auto i = std::size_t(std::floor(pos));
  if (i + 1 >= sorted.size()) return sorted.back();
  return sorted[i] + (pos - double(i)) * (sorted[i + 1] - sorted[i]);
}

Interval stratified_bootstrap(
    std::span<const int> labels,
    const std::function<double(std::span<const std::size_t> rows)>& statistic, int resamples,
    double level, std::uint64_t seed) {
  if (resamples < 1) throw std::invalid_argument("bootstrap: resamples must be >= 1");
  if (!(level > 0 && level < 1)) throw std::invalid_argument("bootstrap: level must be in (0, 1)");
  std::vector<std::vector<std::size_t>> by_label;
  for (std::size_t r = 0; r < labels.size(); ++r) {
    if (labels[r] < 0) throw std::invalid_argument("bootstrap: labels must be >= 0");
    if (std::size_t(labels[r]) >= by_label.size()) by_label.resize(std::size_t(labels[r]) + 1);
    by_label[std::size_t(labels[r])].push_back(r);
  }
  std::mt19937_64 rng(seed);
  std::vector<std::size_t> rows(labels.size());
  std::vector<double> results;
  results.reserve(std::size_t(resamples));
  for (int b = 0; b < resamples; ++b) {
    std::size_t n = 0;
    for (const auto& group : by_label) {
      if (group.empty()) continue;
      std::uniform_int_distribution<std::size_t> pick(0, group.size() - 1);
      for (std::size_t k = 0; k < group.size(); ++k) rows[n++] = group[pick(rng)];
    }
    const double v = statistic(rows);
    if (std::isfinite(v)) results.push_back(v);
  }
  if (results.empty()) return {};
  std::sort(results.begin(), results.end());
  return {quantile_sorted(results, (1 - level) / 2), quantile_sorted(results, (1 + level) / 2)};
}

}  // namespace kinespec::dsp
