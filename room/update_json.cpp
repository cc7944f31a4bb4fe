#include "update_json.hpp"

namespace kinespec::room {

nlohmann::json update_json(const wire::FeatureUpdate& u, bool with_distances) {
  nlohmann::json j{{"stream_id", u.stream_id()},
                   {"seq", u.sequence()},
                   {"label", u.label()},
                   {"confidence", u.confidence()},
                   {"runner_up", u.runner_up()},
                   {"raw_label", u.raw_label()},
                   {"q1", finite_or_null(u.q1())},
                   {"qc", finite_or_null(u.qc())},
                   {"window_fill", u.window_fill()},
                   {"capture_time_ns", u.capture_time_ns()},
                   {"ended", u.ended()},
                   {"end_reason", u.end_reason()},
                   {"model", u.model()}};
  if (with_distances) {
    nlohmann::json d = nlohmann::json::object();
    for (const auto& c : u.distances()) d[c.name()] = finite_or_null(c.distance());
    j["distances"] = std::move(d);
  }
  return j;
}

}  // namespace kinespec::room
