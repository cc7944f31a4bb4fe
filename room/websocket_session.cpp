#include "websocket_session.hpp"

#include "shared_state.hpp"

namespace kinespec::room {

namespace beast = boost::beast;
namespace websocket = beast::websocket;

WebSocketSession::WebSocketSession(boost::asio::ip::tcp::socket&& s, SharedState& state,
                                   bool may_teach)
    : ws_(std::move(s)), state_(state), may_teach_(may_teach) {}

void WebSocketSession::start(beast::http::request<beast::http::string_body> req) {
  ws_.set_option(websocket::stream_base::timeout::suggested(beast::role_type::server));
  ws_.read_message_max(4096);  // the page sends short commands: no buffer grows for more
  ws_.async_accept(req, [self = shared_from_this()](beast::error_code ec) {
    if (ec) return;
    self->state_.join(self);
    self->read();
  });
}

void WebSocketSession::send(std::shared_ptr<const std::string> m) {
  while (queue_.size() >= 4) queue_.erase(queue_.begin() + 1);  // (the front is being written)
  queue_.push_back(std::move(m));
  if (!writing_) write();
}

void WebSocketSession::read() {
  ws_.async_read(buf_, [self = shared_from_this()](beast::error_code ec, std::size_t n) {
    if (ec) {
      self->state_.leave(self);
      return;
    }
    if (self->ws_.got_text())
      self->state_.from_page(
          *self, std::string_view(static_cast<const char*>(self->buf_.data().data()), n));
    self->buf_.consume(n);
    self->read();
  });
}

void WebSocketSession::write() {
  writing_ = true;
  ws_.text(true);
  ws_.async_write(boost::asio::buffer(*queue_.front()),
                  [self = shared_from_this()](beast::error_code ec, std::size_t) {
                    self->queue_.pop_front();
                    if (ec) {
                      self->state_.leave(self);
                      return;
                    }
                    if (!self->queue_.empty())
                      self->write();
                    else
                      self->writing_ = false;
                  });
}

}  // namespace kinespec::room
