#pragma once
/// \file log.hpp
/// Leveled logging to stderr ("kinespec node: warn: ..."). The level is process-wide, set once
/// at start-up by the tool; log() may be called from any thread (one fprintf per line).

#include <cstdio>
#include <string>

namespace kinespec::stream {

enum class LogLevel { error = 0, warn = 1, info = 2, debug = 3 };

inline LogLevel& log_level() {
  static LogLevel level = LogLevel::info;
  return level;
}

/// Parses error|warn|info|debug; throws std::invalid_argument otherwise.
LogLevel parse_log_level(const std::string& s);

inline bool log_enabled(LogLevel l) { return static_cast<int>(l) <= static_cast<int>(log_level()); }

void log(LogLevel l, const std::string& what);

}  // namespace kinespec::stream
