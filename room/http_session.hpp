#pragma once
/// \file http_session.hpp
/// One HTTP connection to the dashboard: GET / HEAD of the page's files (keep-alive; headers
/// <= 8 KiB, bodies <= 4 KiB, 60 s to send a request), or the upgrade to the live WebSocket
/// when SharedState lets it (403 for a foreign Host or Origin, 503 when full).

#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <memory>
#include <optional>
#include <string>
#include <utility>  // before Asio: boost 1.74 uses std::exchange without it

namespace kinespec::room {

class SharedState;

class HttpSession : public std::enable_shared_from_this<HttpSession> {
 public:
  HttpSession(boost::asio::ip::tcp::socket&& s, SharedState& state);
  void read();

 private:
  using Response = boost::beast::http::response<boost::beast::http::string_body>;
  void on_request();
  /// An answer and the end of the connection.
  void refuse(boost::beast::http::status status, const std::string& why);
  void write(const std::shared_ptr<Response>& res);

  boost::beast::tcp_stream stream_;
  boost::beast::flat_buffer buf_;
  std::optional<boost::beast::http::request_parser<boost::beast::http::string_body>> parser_;
  boost::beast::http::request<boost::beast::http::string_body> req_;
  SharedState& state_;
};

}  // namespace kinespec::room
