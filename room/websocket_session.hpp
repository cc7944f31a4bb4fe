#pragma once
/// \file websocket_session.hpp
/// One browser's live WebSocket: text frames out (hello, ticks, teaching answers; at most 4
/// queued, a slow page loses its older ones, never the newest), short commands in (<= 4 KiB, to
/// SharedState::from_page). Lives as long as its reads and writes hold it (shared_from_this).

#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>
#include <deque>
#include <memory>
#include <string>
#include <utility>  // before Asio: boost 1.74 uses std::exchange without it

#include "shared_state.hpp"

namespace kinespec::room {

class WebSocketSession final : public Page,
                               public std::enable_shared_from_this<WebSocketSession> {
 public:
  /// `may_teach`: the page offered the teaching token and may teach (teach_gate.hpp).
  WebSocketSession(boost::asio::ip::tcp::socket&& s, SharedState& state, bool may_teach);
  [[nodiscard]] bool may_teach() const noexcept override { return may_teach_; }
  /// Accepts the upgrade `req` (already checked by the HTTP session) and joins the room.
  void start(boost::beast::http::request<boost::beast::http::string_body> req);
  void send(std::shared_ptr<const std::string> message) override;

 private:
  void read();
  void write();
  boost::beast::websocket::stream<boost::beast::tcp_stream> ws_;
  boost::beast::flat_buffer buf_;
  std::deque<std::shared_ptr<const std::string>> queue_;
  bool writing_ = false;
  SharedState& state_;
  const bool may_teach_;
};

}  // namespace kinespec::room
