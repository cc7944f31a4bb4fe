#include "teach_relay.hpp"

#include <nlohmann/json.hpp>

#include "stream/json_text.hpp"
#include "stream/text.hpp"

namespace kinespec::room {

using nlohmann::json;

namespace {
json refusal(const std::string& command, const std::string& why) {
  return {{"type", "teach"}, {"command", command}, {"ok", false}, {"message", why}};
}
}  // namespace

TeachRelay::TeachRelay(const std::string& endpoint, const stream::CurveClient& curve,
                       RoomState& room, SharedState& pages)
    : room_(room), pages_(pages) {
  if (endpoint.empty()) return;
  control_.emplace(ctx_, endpoint, curve);
  command("examples", {"examples"});  // what the session holds already
}

void TeachRelay::command(const std::string& name, std::vector<std::string> request) {
  if (commands_.size() >= kMaxWaiting) {
    pages_.broadcast(stream::json_text(
        refusal(name, std::to_string(kMaxWaiting) + " commands wait for the node already")));
    return;
  }
  commands_.emplace_back(name, std::move(request));
}

void TeachRelay::from_page(std::string_view text) {
  const json m = json::parse(text, nullptr, false);
  if (!m.is_object() || m.value("type", "") != "teach") return;
  const std::string c = m.value("command", "");
  const auto str = [&](const char* k) {
    const auto it = m.find(k);
    return it != m.end() && it->is_string() ? it->get<std::string>() : std::string();
  };
  const auto refuse = [&](const std::string& why) {
    pages_.broadcast(stream::json_text(refusal(c, why)));
  };
  if (!control_) return refuse("this dashboard was started without --control: it cannot teach");
  if (c == "example")
    command(c, {c, str("stream"), str("label")});
  else if (c == "stop")
    command(c, {c, str("stream")});
  else if (c == "undo" || c == "examples" || c == "train" || c == "rollback")
    command(c, {c});
  else
    refuse("'" + stream::printable(c) + "' is no teaching command");
}

void TeachRelay::answer(const std::string& name, const stream::ControlClient::Reply& r) {
  if (r.ok && name == "show") {
    const json j = json::parse(r.text, nullptr, false);
    if (!j.is_object() || !j.contains("model")) return;
    room_.categories.clear();
    for (const auto& c : j["model"].value("centroids", json::array()))
      room_.categories.push_back({c.value("name", ""), {c.value("q1", 0.0), c.value("qc", 0.0)}});
    pages_.broadcast(stream::json_text(json{{"type", "categories"},
                                            {"model", j["model"].value("id", "")},
                                            {"categories", room_.categories_json()}}));
    return;
  }
  json out{{"type", "teach"}, {"command", name}, {"ok", r.ok}, {"message", r.text}};
  if (r.ok && name == "rollback") {
    out["message"] = "labelling with " + r.text;
  } else if (r.ok) {  // the teaching commands answer with the session's state
    const json j = json::parse(r.text, nullptr, false);
    if (j.is_object()) {
      out["message"] = j.value("message", "");
      room_.teaching = j.value("teaching", json(nullptr));
      out["teaching"] = room_.teaching;
      if (j.contains("model")) out["model"] = j["model"];
    }
  }
  pages_.broadcast(stream::json_text(out));
}

void TeachRelay::poll() {
  if (!control_) return;
  if (!room_.model().empty() && room_.model() != shown_model_) {
    shown_model_ = room_.model();
    command("show", {"show"});
  }
  if (auto r = control_->poll()) {
    const std::string name = commands_.front().first;
    commands_.pop_front();
    answer(name, *r);
  }
  if (!control_->busy() && !commands_.empty())
    (void)control_->send(commands_.front().second,
                         std::chrono::seconds(commands_.front().first == "train" ? 60 : 5));
}

}  // namespace kinespec::room
