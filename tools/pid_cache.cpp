// getpid() without a system call. libzmq checks getpid() against the pid it was created in
// (its fork check) on every command it signals or receives: 5 system calls in every round of
// the node, which under a paravirtualised kernel cost as much as a frame's analysis (bench/README,
// "A light room"). glibc stopped caching the pid in 2.25; the executable's definition comes first
// in symbol lookup, so this one is every library's getpid(). The cache is refreshed in the child
// of a fork(); nothing in kinespec calls clone() or vfork() and then getpid() before exec.
#include <pthread.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <atomic>

namespace {
std::atomic<pid_t> cached_pid{0};

pid_t system_pid() noexcept { return pid_t(::syscall(SYS_getpid)); }

void refresh_in_child() noexcept { cached_pid.store(system_pid(), std::memory_order_relaxed); }

[[maybe_unused]] const bool registered = [] {
  ::pthread_atfork(nullptr, nullptr, refresh_in_child);
  refresh_in_child();
  return true;
}();
}  // namespace

extern "C" pid_t getpid() noexcept {
  const pid_t p = cached_pid.load(std::memory_order_relaxed);
  return p != 0 ? p : system_pid();
}
