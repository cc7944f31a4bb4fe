#pragma once
/// \file shared_state.hpp
/// What the dashboard's HTTP and WebSocket sessions share (Beast's chat-multi layout: listener,
/// http_session, websocket_session, shared_state): the page's files, the open WebSockets, who
/// may open one, and the hooks into the room (the hello a new page gets, what a page sends).
/// One thread: the dashboard's io_context.

#include <boost/beast/http.hpp>
#include <functional>
#include <map>
#include <memory>
#include <set>
#include <string>
#include <string_view>
#include <utility>  // before Asio: boost 1.74 uses std::exchange without it

#include "dashboard_config.hpp"
#include "teach_gate.hpp"

namespace kinespec::room {

/// A page's live connection as the shared state sees it (WebSocketSession is one): what it is
/// sent, and whether it may teach.
class Page {
 public:
  virtual ~Page() = default;
  virtual void send(std::shared_ptr<const std::string> message) = 0;
  [[nodiscard]] virtual bool may_teach() const noexcept = 0;
};

class SharedState {
 public:
  /// Reads every file under `assets` (index.html must be there). Throws std::runtime_error.
  void load_assets(const std::string& assets);
  /// The file served at `path` ("/app.js"): (body, MIME type), or nullptr.
  [[nodiscard]] const std::pair<std::string, std::string>* file(const std::string& path) const;

  /// Who may open the live WebSocket: these Host values, and pages of these Origins.
  void allow(std::set<std::string> hosts, std::set<std::string> origins, std::size_t max_clients);
  /// Why an upgrade request is refused ("" when it is not): a page of another origin must not
  /// read the performers (cross-site WebSocket hijacking), nor a rebound DNS name reach it.
  [[nodiscard]] std::string refusal(
      const boost::beast::http::request<boost::beast::http::string_body>& req) const;
  [[nodiscard]] bool full() const noexcept { return sessions_.size() >= max_clients_; }
  [[nodiscard]] std::size_t max_clients() const noexcept { return max_clients_; }

  /// Who may teach (a page offers the token when its WebSocket opens).
  TeachGate gate;

  void join(const std::shared_ptr<Page>& s);
  void leave(const std::shared_ptr<Page>& s);
  /// The same text to every open WebSocket (each queues it; a slow page loses older ticks).
  void broadcast(const std::string& text);
  [[nodiscard]] bool anyone() const noexcept { return !sessions_.empty(); }

  /// A page's message: a teacher's goes to `from_page`; a teaching command of a page that may
  /// not teach is answered to that page alone (counted), never passed on.
  void from_page(Page& s, std::string_view text);

  std::function<std::string(bool may_teach)> hello;  // what a page gets when it connects
  std::function<void(std::string_view)> teacher_says;  // a teaching page's message
  DashboardCounters* counters = nullptr;

 private:
  std::map<std::string, std::pair<std::string, std::string>> files_;  // path -> (body, mime)
  std::set<std::shared_ptr<Page>> sessions_;
  std::set<std::string> origins_, hosts_;
  std::size_t max_clients_ = 64;
};

}  // namespace kinespec::room
