#include "osc.hpp"

#include <lo/lo.h>

#include <cmath>
#include <stdexcept>
#include <utility>

#include "stream/rate_schedule.hpp"
#include "stream/wire.hpp"

namespace kinespec::room {

OscOut::OscOut(const std::string& hp, double max_hz) : where_(hp) {
  const auto colon = hp.rfind(':');
  if (colon == std::string::npos || colon == 0 || colon + 1 >= hp.size() ||
      hp.find_first_not_of("0123456789", colon + 1) != std::string::npos)
    throw std::invalid_argument("--osc '" + hp + "' is not HOST:PORT (e.g. 127.0.0.1:7000)");
  if (!(max_hz >= 0) || !std::isfinite(max_hz))
    throw std::invalid_argument("--osc-hz must be >= 0");
  if (max_hz > 0)
    min_gap_ = std::chrono::duration_cast<std::chrono::steady_clock::duration>(
        std::chrono::duration<double>(1.0 / max_hz));
  address_ = lo_address_new(hp.substr(0, colon).c_str(), hp.substr(colon + 1).c_str());
  if (!address_) throw std::invalid_argument("--osc '" + hp + "': cannot resolve");
}

OscOut::~OscOut() {
  if (address_) lo_address_free(static_cast<lo_address>(address_));
}

OscOut::OscOut(OscOut&& o) noexcept
    : address_(std::exchange(o.address_, nullptr)),
      where_(std::move(o.where_)),
      min_gap_(o.min_gap_),
      last_(std::move(o.last_)),
      sent_(o.sent_),
      errors_(o.errors_) {}

bool OscOut::send(const wire::FeatureUpdate& u, std::chrono::steady_clock::time_point now) {
  // An id outside the node's own rule ([A-Za-z0-9_.:-], none of them special in an OSC
  // address) would make a pattern (`*`, `{a,b}`, `[`) or cut the address (NUL): not sent, so
  // that no update of another publisher than a node addresses other streams' receivers.
  if (!stream::valid_stream_id(u.stream_id())) {
    ++errors_;
    return false;
  }
  if (u.ended()) {
    last_.erase(u.stream_id());
  } else {
    // each stream's bundles on a schedule of 1 / max_hz: one that comes up to a quarter period
    // early still goes out (updates that arrive at the rate itself, with jitter, all do); the
    // others cost a lookup, no bundle
    auto& due = last_.try_emplace(u.stream_id(), now).first->second;
    if (!stream::take_if_due(due, now, min_gap_, min_gap_ / 4)) return true;
  }
  const std::string base = "/kinespec/" + u.stream_id();
  lo_timetag immediately{0, 1};  // LO_TT_IMMEDIATE, a C compound literal C++ lacks
  lo_bundle b = lo_bundle_new(immediately);
  if (u.ended()) {
    lo_message m = lo_message_new();
    lo_message_add_string(m, u.end_reason().c_str());
    lo_bundle_add_message(b, (base + "/ended").c_str(), m);
  } else {
    lo_message f = lo_message_new();
    lo_message_add_float(f, float(u.q1()));
    lo_message_add_float(f, float(u.qc()));
    lo_message_add_float(f, float(u.window_fill()));
    lo_bundle_add_message(b, (base + "/features").c_str(), f);
    lo_message l = lo_message_new();
    lo_message_add_string(l, u.label().c_str());
    lo_message_add_float(l, float(u.confidence()));
    lo_message_add_string(l, u.runner_up().c_str());
    lo_bundle_add_message(b, (base + "/label").c_str(), l);
  }
  const int r = lo_send_bundle(static_cast<lo_address>(address_), b);
  lo_bundle_free_recursive(b);
  if (r < 0) {
    ++errors_;
    return false;
  }
  ++sent_;
  return true;
}

}  // namespace kinespec::room
