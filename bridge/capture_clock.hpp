#pragma once
/// \file capture_clock.hpp
/// A capture system's timestamps on this machine's clock.

#include <cstdint>

namespace kinespec::bridge {

/// A capture system's timestamps on this machine's clock: the offset between the two is taken
/// at the first frame of a session (reset() for the next one), so capture times keep the
/// system's own spacing.
class CaptureClock {
 public:
  void reset() noexcept { has_offset_ = false; }
  /// The local time (CLOCK_REALTIME ns) of a frame stamped `system_ns` that arrived at
  /// `arrived_ns`.
  [[nodiscard]] std::uint64_t local(std::int64_t system_ns, std::uint64_t arrived_ns) noexcept {
    if (!has_offset_) {
      offset_ns_ = std::int64_t(arrived_ns) - system_ns;
      has_offset_ = true;
    }
    return std::uint64_t(offset_ns_ + system_ns);
  }

 private:
  std::int64_t offset_ns_ = 0;
  bool has_offset_ = false;
};

}  // namespace kinespec::bridge
