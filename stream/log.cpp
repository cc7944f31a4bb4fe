#include "log.hpp"

#include <google/protobuf/stubs/logging.h>

#include <atomic>
#include <mutex>
#include <set>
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

namespace {
std::atomic<std::uint64_t> g_protobuf_messages{0};

void protobuf_handler(google::protobuf::LogLevel level, const char* file, int line,
                      const std::string& message) {
  g_protobuf_messages.fetch_add(1, std::memory_order_relaxed);
  static std::mutex m;
  static std::set<std::pair<std::string, int>> seen;
  {
    std::lock_guard lk(m);
    if (!seen.insert({file ? file : "", line}).second) return;
  }
  log(level >= google::protobuf::LOGLEVEL_ERROR ? LogLevel::warn : LogLevel::debug,
      "protobuf: " + message + " (further messages of this kind are only counted)");
}
}  // namespace

void route_protobuf_log() { google::protobuf::SetLogHandler(&protobuf_handler); }

std::uint64_t protobuf_messages() { return g_protobuf_messages.load(std::memory_order_relaxed); }

}  // namespace kinespec::stream
