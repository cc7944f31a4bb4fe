#include "clip_arg.hpp"

#include <cmath>
#include <filesystem>
#include <stdexcept>

namespace kinespec::tools {

ClipArg parse_clip_arg(const std::string& arg) {
  const auto at = arg.rfind('@');
  if (at == std::string::npos || std::filesystem::exists(arg)) return {arg, std::nullopt};
  const std::string rate = arg.substr(at + 1);
  std::size_t used = 0;
  double r = 0;
  try {
    r = std::stod(rate, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used != rate.size() || !(r > 0) || !std::isfinite(r))
    throw std::invalid_argument("'" + arg + "': the rate after @ must be a positive number of Hz");
  return {arg.substr(0, at), r};
}

std::optional<double> clip_rate_hz(const ClipArg& clip, std::optional<double> rate_option) {
  if (clip.rate_hz) return clip.rate_hz;
  if (rate_option) return rate_option;
  return learn::manifest_rate_hz(clip.path);
}

}  // namespace kinespec::tools
