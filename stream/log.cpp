#include "log.hpp"

#include <stdexcept>

namespace kinespec::stream {

LogLevel parse_log_level(const std::string& s) {
  if (s == "error") return LogLevel::error;
  if (s == "warn") return LogLevel::warn;
  if (s == "info") return LogLevel::info;
  if (s == "debug") return LogLevel::debug;
  throw std::invalid_argument("log level '" + s + "' (expected error, warn, info or debug)");
}

void log(LogLevel l, const std::string& what) {
  if (!log_enabled(l)) return;
  static const char* names[] = {"error", "warn", "info", "debug"};
  std::fprintf(stderr, "kinespec: %s: %s\n", names[static_cast<int>(l)], what.c_str());
}

}  // namespace kinespec::stream
