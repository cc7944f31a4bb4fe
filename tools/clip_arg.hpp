#pragma once
/// \file clip_arg.hpp
/// A clip named on the command line (`FILE` or `FILE@RATE`) and the rate to read it at.

#include <optional>
#include <string>

#include "learn/clip_set.hpp"

namespace kinespec::tools {

/// A clip named on the command line, `FILE` or `FILE@RATE` (RATE in Hz, > 0).
struct ClipArg {
  std::string path;
  std::optional<double> rate_hz;  ///< from @RATE
};
/// Splits `FILE@RATE` (when FILE@RATE is not itself an existing file). Throws
/// std::invalid_argument naming the argument on a RATE that is not a positive number.
[[nodiscard]] ClipArg parse_clip_arg(const std::string& arg);

/// The frame rate to use for a clip: `@RATE`, else `--rate-hz`, else its manifest's, else
/// std::nullopt (the file's own).
[[nodiscard]] std::optional<double> clip_rate_hz(const ClipArg& clip,
                                                 std::optional<double> rate_option);

}  // namespace kinespec::tools
