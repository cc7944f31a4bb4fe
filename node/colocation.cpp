#include "node/colocation.hpp"

#include <dirent.h>
#include <unistd.h>

#include <cstdio>
#include <fstream>
#include <string>

#include "stream/log.hpp"

namespace kinespec::node {

using namespace kinespec::stream;  // (the wire, its value types, files)

using Action = ColocationPolicy::Action;

Action ColocationPolicy::on_load(double messages_per_s, clock::time_point now) {
  if (gave_up_) return Action::none;
  if (pinned_) {
    if (messages_per_s <= kHeavyMessagesPerSecond) return Action::none;
    pinned_ = light_ = false;
    return Action::unpin;
  }
  if (!(messages_per_s < kLightMessagesPerSecond)) {
    light_ = false;
    return Action::none;
  }
  if (!light_) {
    light_ = true;
    light_since_ = now;
  }
  if (now - light_since_ < kSettle || now < backed_off_until_) return Action::none;
  pinned_ = true;
  next_check_ = now + kCheckPeriod;
  return Action::pin;
}

Action ColocationPolicy::on_wait(double mean_wait_us, clock::time_point now) {
  next_check_ = now + kCheckPeriod;
  if (!pinned_ || !(mean_wait_us > kContendedWaitUs)) return Action::none;
  pinned_ = light_ = false;
  backed_off_until_ = now + kBackOff;
  return Action::unpin;
}

std::vector<pid_t> ThreadColocation::io_threads() const {
  const std::string want = std::to_string(prefix_) + "/ZMQbg/IO/";
  std::vector<pid_t> out;
  DIR* dir = ::opendir("/proc/self/task");
  if (!dir) return out;
  while (const dirent* e = ::readdir(dir)) {
    if (e->d_name[0] == '.') continue;
    std::ifstream comm(std::string("/proc/self/task/") + e->d_name + "/comm");
    std::string name;
    if (std::getline(comm, name) && name.compare(0, want.size(), want) == 0)
      out.push_back(pid_t(std::stol(e->d_name)));
  }
  ::closedir(dir);
  return out;
}

int ThreadColocation::pin() {
  if (pinned()) return -1;
  cpu_set_t mine;
  CPU_ZERO(&mine);
  if (::sched_getaffinity(0, sizeof mine, &mine) != 0 || CPU_COUNT(&mine) < 2) return -1;
  const int cpu = ::sched_getcpu();
  if (cpu < 0) return -1;
  cpu_set_t one;
  CPU_ZERO(&one);
  CPU_SET(cpu, &one);
  for (const pid_t tid : io_threads()) {
    cpu_set_t theirs;
    CPU_ZERO(&theirs);
    if (::sched_getaffinity(tid, sizeof theirs, &theirs) != 0 || !CPU_ISSET(cpu, &theirs)) continue;
    if (::sched_setaffinity(tid, sizeof one, &one) == 0) saved_.push_back({tid, theirs});
  }
  if (saved_.empty()) return -1;  // nothing to be beside
  if (::sched_setaffinity(0, sizeof one, &one) != 0) {
    unpin();
    return -1;
  }
  saved_.push_back({::gettid(), mine});
  mean_run_queue_wait_us();  // from now on
  cpu_ = cpu;
  return cpu;
}

void ThreadColocation::unpin() {
  for (const Saved& s : saved_) (void)::sched_setaffinity(s.tid, sizeof s.cpus, &s.cpus);
  saved_.clear();
}

double ThreadColocation::mean_run_queue_wait_us() {
  // "time on the CPU (ns) time waiting for it (ns) times run" (Documentation/scheduler/sched-stats)
  std::FILE* f = std::fopen("/proc/thread-self/schedstat", "r");
  if (!f) return -1;
  unsigned long long run_ns = 0, wait_ns = 0, runs = 0;
  const int n = std::fscanf(f, "%llu %llu %llu", &run_ns, &wait_ns, &runs);
  std::fclose(f);
  if (n != 3) return -1;
  const double waited = double(wait_ns - last_wait_ns_), ran = double(runs - last_runs_);
  last_wait_ns_ = wait_ns;
  last_runs_ = runs;
  return ran > 0 ? waited / ran / 1000 : 0;
}

void LightLoadColocation::update(double messages_per_s, ColocationPolicy::clock::time_point now) {
  if (!enabled_) return;
  act(policy_.on_load(messages_per_s, now));
  if (policy_.due_check(now)) act(policy_.on_wait(threads_.mean_run_queue_wait_us(), now));
}

void LightLoadColocation::stop() { threads_.unpin(); }

void LightLoadColocation::act(ColocationPolicy::Action a) {
  if (a == Action::unpin) {
    threads_.unpin();
    log(LogLevel::debug, "node: the receiving thread and ZeroMQ's I/O thread free again");
    return;
  }
  if (a != Action::pin) return;
  const int cpu = threads_.pin();
  if (cpu < 0) {
    policy_.give_up();
    log(LogLevel::debug, "node: light load, but no CPU to share with ZeroMQ's I/O thread");
    return;
  }
  log(pins_++ ? LogLevel::debug : LogLevel::info,
      "node: light load: the receiving thread and ZeroMQ's I/O thread on CPU " +
          std::to_string(cpu) + " while it lasts (--colocate off: never)");
}

}  // namespace kinespec::node
