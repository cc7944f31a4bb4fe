#include "embedding.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace kinespec::dsp {

namespace {
constexpr std::array<std::string_view, kEmbeddingParts> kNames = {"features", "posture_mean",
                                                                  "posture_std", "joint_speed"};
}

std::string_view to_string(EmbeddingPart p) noexcept { return kNames[std::size_t(p)]; }

EmbeddingPart parse_embedding_part(std::string_view s) {
  for (std::size_t i = 0; i < kNames.size(); ++i)
    if (s == kNames[i]) return EmbeddingPart(i);
  throw std::invalid_argument("embedding part '" + std::string(s) +
                              "' is not one of features, posture_mean, posture_std, joint_speed");
}

std::vector<EmbeddingPart> parse_embedding_parts(std::string_view list) {
  std::vector<EmbeddingPart> parts;
  std::size_t start = 0;
  while (start <= list.size()) {
    const std::size_t end = std::min(list.find(',', start), list.size());
    const auto p = parse_embedding_part(list.substr(start, end - start));
    if (std::find(parts.begin(), parts.end(), p) != parts.end())
      throw std::invalid_argument("embedding part '" + std::string(to_string(p)) +
                                  "' is listed twice");
    parts.push_back(p);
    start = end + 1;
  }
  return parts;
}

std::string to_string(const std::vector<EmbeddingPart>& parts) {
  std::string s;
  for (const auto p : parts) {
    if (!s.empty()) s += ',';
    s += to_string(p);
  }
  return s;
}

double posture_spread(std::span<const double> e) noexcept {
  const auto r = part_range(EmbeddingPart::posture_std);
  double s = 0;
  for (std::size_t i = r.offset; i < r.offset + r.size; ++i) s += e[i] * e[i];
  return std::sqrt(s / double(r.size));
}

std::vector<int> embedding_indices(const std::vector<EmbeddingPart>& parts) {
  std::vector<int> idx;
  for (const auto p : parts) {
    const auto r = part_range(p);
    for (std::size_t i = 0; i < r.size; ++i) idx.push_back(int(r.offset + i));
  }
  return idx;
}

}  // namespace kinespec::dsp
