#pragma once
/// \file update_json.hpp
/// The one mapping of a feature update to JSON, for every reader that speaks JSON:
/// `kinespec subscribe --json` prints it one update a line, the dashboard sends it per performer
/// in its ticks (dashboard/protocol.md). Keys: stream_id, seq, label, confidence, runner_up,
/// raw_label, q1, qc (null while nobody moves: -inf), window_fill, capture_time_ns, ended,
/// end_reason, model, distances ({category: distance}).

#include <cmath>
#include <nlohmann/json.hpp>

#include "kinespec.pb.h"

namespace kinespec::room {

/// `with_distances` false leaves `distances` out (the page shows none: 500 performers' would be
/// 150 KB a tick).
[[nodiscard]] nlohmann::json update_json(const wire::FeatureUpdate& u, bool with_distances = true);

/// A double as JSON, null when it is not finite (JSON has no infinities).
[[nodiscard]] inline nlohmann::json finite_or_null(double x) {
  return std::isfinite(x) ? nlohmann::json(x) : nlohmann::json(nullptr);
}

}  // namespace kinespec::room
