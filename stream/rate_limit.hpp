#pragma once
/// \file rate_limit.hpp
/// A token bucket: at most `burst` events at once and `per_s` a second on average. For what a
/// client can make happen too often (model switches over the control socket) and for log
/// lines a hostile or broken peer could repeat without end. One owner thread; never
/// allocates, never throws after construction.

#include <algorithm>
#include <chrono>
#include <stdexcept>

namespace kinespec::stream {

class RateLimit {
 public:
  using clock = std::chrono::steady_clock;
  /// Throws std::invalid_argument unless burst >= 1 and per_s > 0.
  RateLimit(double burst, double per_s) : burst_(burst), per_s_(per_s), tokens_(burst) {
    if (!(burst >= 1) || !(per_s > 0))
      throw std::invalid_argument("a rate limit needs burst >= 1 and a rate > 0");
  }
  /// Takes one event if the bucket holds one (true), else leaves it (false).
  bool try_take(clock::time_point now) noexcept {
    refill(now);
    if (tokens_ < 1) return false;
    tokens_ -= 1;
    return true;
  }
  /// Takes one event whether or not the bucket holds one (it may go below zero: what was asked
  /// before and must happen all the same, e.g. a training's switch, delays the next ones).
  void take(clock::time_point now) noexcept {
    refill(now);
    tokens_ -= 1;
  }
  /// Seconds until try_take() would succeed (0 if it would now).
  [[nodiscard]] double wait_s(clock::time_point now) noexcept {
    refill(now);
    return tokens_ >= 1 ? 0.0 : (1 - tokens_) / per_s_;
  }
  [[nodiscard]] double burst() const noexcept { return burst_; }
  [[nodiscard]] double per_s() const noexcept { return per_s_; }

 private:
  void refill(clock::time_point now) noexcept {
    if (now > last_)
      tokens_ = std::min(burst_, tokens_ + std::chrono::duration<double>(now - last_).count() * per_s_);
    last_ = std::max(last_, now);
  }
  double burst_, per_s_, tokens_;
  clock::time_point last_{};
};

}  // namespace kinespec::stream
