#pragma once
// SIGINT / SIGTERM -> a stop flag that long-running subcommands poll.
#include <atomic>
#include <chrono>
#include <csignal>
#include <thread>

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
  // a file over the size limit (ulimit -f) is a write error (EFBIG) the recorders report and
  // go on from, not the end of the process
  std::signal(SIGXFSZ, SIG_IGN);
}

/// --duration S: a thread that sets stop_requested() after `duration_s` seconds (none if < 0).
/// Join it after the work stopped (it ends at once when the stop came from elsewhere); a
/// command that throws instead leaves it through its destructor, which stops it and joins
/// (a std::thread still joinable there would end the process).
[[nodiscard]] inline std::jthread stop_after(double duration_s) {
  if (duration_s < 0) return {};
  return std::jthread([duration_s](std::stop_token unwound) {
    const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(duration_s);
    while (!unwound.stop_requested() && !stop_requested().load() &&
           std::chrono::steady_clock::now() < end)
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    if (!unwound.stop_requested()) stop_requested() = true;
  });
}

}  // namespace kinespec::tools
