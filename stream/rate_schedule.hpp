#pragma once
/// \file rate_schedule.hpp
/// One event a period on average: how a stream is thinned to a rate, by the node's
/// --publish-hz (in frames) and by the dashboard's --osc-hz (in time).

namespace kinespec::stream {

/// Whether an event at `at` is taken by the schedule whose next event is due at `due`: it is
/// if it comes no more than `early` before `due`. A taken event moves `due` a period on (so the
/// rate holds on average, whatever the jitter), or to a period after `at` when `at` lies a
/// period or more past `due` (after a gap the schedule starts again from there).
template <class Time, class Duration>
[[nodiscard]] constexpr bool take_if_due(Time& due, Time at, Duration period,
                                         Duration early) noexcept {
  if (at + early < due) return false;
  due = at - due >= period ? at + period : due + period;
  return true;
}

}  // namespace kinespec::stream
