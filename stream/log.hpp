#pragma once
/// \file log.hpp
/// Leveled logging to stderr ("kinespec node: warn: ..."). The level is process-wide, set once
/// at start-up by the tool; log() may be called from any thread (one fprintf per line).

#include <cstdint>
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

/// Routes protobuf's own log lines (e.g. one "[libprotobuf ERROR ...] invalid UTF-8" per
/// datagram a hostile sender crafts) through log(): the first of each kind (source line) is
/// logged as a warning, the rest only counted (protobuf_messages()). Call once, at start-up,
/// before any thread parses (protobuf's SetLogHandler is not thread-safe).
void route_protobuf_log();
[[nodiscard]] std::uint64_t protobuf_messages();

}  // namespace kinespec::stream
