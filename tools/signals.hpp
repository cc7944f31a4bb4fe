#pragma once
// SIGINT / SIGTERM -> a stop flag that long-running subcommands poll.
#include <atomic>
#include <csignal>

namespace kinespec::tools {

inline std::atomic<bool>& stop_requested() {
  static std::atomic<bool> flag{false};
  return flag;
}

/// Installs handlers that set stop_requested(); a second signal exits at once.
inline void install_stop_handlers() {
  auto handler = +[](int) {
    if (stop_requested().exchange(true)) std::_Exit(130);
  };
  std::signal(SIGINT, handler);
  std::signal(SIGTERM, handler);
}

}  // namespace kinespec::tools
