#pragma once
/// \file teach_relay.hpp
/// The pages' teaching commands passed to the node's control socket (dashboard --control), one
/// at a time, and its answers back to every page; also asks the node for its model's centroids
/// when its status names a new model, so the plane draws the categories it labels with.
/// The dashboard's thread.

#include <deque>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>
#include <zmq.hpp>

#include "room_state.hpp"
#include "shared_state.hpp"
#include "stream/control_client.hpp"

namespace kinespec::room {

class TeachRelay {
 public:
  /// Without `endpoint` ("") every teaching command is refused, saying why.
  TeachRelay(const std::string& endpoint, const stream::CurveClient& curve, RoomState& room,
             SharedState& pages);
  [[nodiscard]] bool enabled() const noexcept { return control_.has_value(); }
  /// A page's message: {"type":"teach","command":C,"stream"?,"label"?} (dashboard/protocol.md).
  void from_page(std::string_view text);
  /// Sends the next waiting command once the last is answered, tells every page the answer,
  /// and asks for the centroids of a model the node switched to. Often (every 20 ms).
  void poll();

  static constexpr std::size_t kMaxWaiting = 32;  ///< commands queued for the node

 private:
  void command(const std::string& name, std::vector<std::string> request);
  void answer(const std::string& name, const stream::ControlClient::Reply& r);
  zmq::context_t ctx_{1};
  std::optional<stream::ControlClient> control_;
  std::deque<std::pair<std::string, std::vector<std::string>>> commands_;  // (name, request)
  std::string shown_model_;  // whose centroids the plane has
  RoomState& room_;
  SharedState& pages_;
};

}  // namespace kinespec::room
