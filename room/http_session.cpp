#include "http_session.hpp"

#include <boost/beast/websocket.hpp>

#include "shared_state.hpp"
#include "websocket_session.hpp"

namespace kinespec::room {

namespace beast = boost::beast;
namespace http = beast::http;
using tcp = boost::asio::ip::tcp;

HttpSession::HttpSession(tcp::socket&& s, SharedState& state)
    : stream_(std::move(s)), state_(state) {}

void HttpSession::read() {
  parser_.emplace();
  parser_->header_limit(8192);
  parser_->body_limit(4096);
  stream_.expires_after(std::chrono::seconds(60));
  http::async_read(stream_, buf_, *parser_,
                   [self = shared_from_this()](beast::error_code ec, std::size_t) {
                     if (ec == http::error::header_limit) {
                       self->req_ = {};
                       return self->refuse(http::status::request_header_fields_too_large,
                                           "request headers over 8 KiB");
                     }
                     if (ec) return;
                     self->req_ = self->parser_->release();
                     self->on_request();
                   });
}

void HttpSession::on_request() {
  if (beast::websocket::is_upgrade(req_)) {
    if (const auto why = state_.refusal(req_); !why.empty()) {
      ++state_.counters->refused_origin;
      return refuse(http::status::forbidden, why);
    }
    beast::error_code ec;
    const auto peer = stream_.socket().remote_endpoint(ec);
    if (ec) return;  // (gone already)
    const auto verdict = state_.gate.judge(
        TeachGate::offered(std::string_view(req_.target().data(), req_.target().size())),
        peer.address());
    if (verdict == TeachGate::Verdict::wrong_token ||
        verdict == TeachGate::Verdict::not_from_here) {
      ++state_.counters->refused_token;
      return refuse(http::status::forbidden,
                    verdict == TeachGate::Verdict::wrong_token
                        ? "not this dashboard's teaching token"
                        : "teaching from other machines is off (dashboard --remote-teach)");
    }
    if (state_.full()) {
      ++state_.counters->refused_full;
      return refuse(http::status::service_unavailable,
                    std::to_string(state_.max_clients()) + " clients already");
    }
    stream_.expires_never();
    std::make_shared<WebSocketSession>(stream_.release_socket(), state_,
                                       verdict == TeachGate::Verdict::teacher)
        ->start(std::move(req_));
    return;
  }
  auto res = std::make_shared<Response>();
  res->version(req_.version());
  res->keep_alive(req_.keep_alive());
  res->set(http::field::server, "kinespec dashboard");
  std::string path(req_.target());
  if (const auto q = path.find('?'); q != std::string::npos) path.resize(q);
  if (path == "/") path = "/index.html";
  const auto* f = state_.file(path);
  if (req_.method() != http::verb::get && req_.method() != http::verb::head) {
    res->result(http::status::method_not_allowed);
    res->body() = "GET only\n";
  } else if (!f) {
    res->result(http::status::not_found);
    res->set(http::field::content_type, "text/plain");
    res->body() = "not found: " + path + "\n";
  } else {
    res->result(http::status::ok);
    res->set(http::field::content_type, f->second);
    res->set(http::field::cache_control, "no-cache");
    if (req_.method() == http::verb::get) res->body() = f->first;
  }
  res->prepare_payload();
  if (req_.method() == http::verb::head && f) res->content_length(f->first.size());  // as GET
  write(res);
}

void HttpSession::refuse(http::status status, const std::string& why) {
  auto res = std::make_shared<Response>(status, req_.version());
  res->set(http::field::server, "kinespec dashboard");
  res->set(http::field::content_type, "text/plain");
  res->body() = why + "\n";
  res->keep_alive(false);
  res->prepare_payload();
  write(res);
}

void HttpSession::write(const std::shared_ptr<Response>& res) {
  http::async_write(stream_, *res,
                    [self = shared_from_this(), res](beast::error_code ec, std::size_t) {
                      if (ec || !res->keep_alive()) {
                        beast::error_code ignore;
                        self->stream_.socket().shutdown(tcp::socket::shutdown_send, ignore);
                        return;
                      }
                      self->read();
                    });
}

}  // namespace kinespec::room
