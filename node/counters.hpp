#pragma once
/// \file counters.hpp
/// What a node counts (per shard, summed for the status message and counters()).

#include <array>
#include <cstdint>

#include "stream/wire.hpp"

namespace kinespec::node {

struct NodeCounters {
  std::uint64_t frames_in = 0;
  std::uint64_t updates_out = 0;
  std::uint64_t streams_refused = 0;
  std::uint64_t streams_closed = 0;
  std::uint64_t window_restarts = 0;
  std::array<std::uint64_t, stream::kDropReasons> drops{};
  NodeCounters& operator+=(const NodeCounters& o);
};

}  // namespace kinespec::node
