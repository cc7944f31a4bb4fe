#include "listener.hpp"

#include <boost/beast/core/error.hpp>

#include "http_session.hpp"
#include "shared_state.hpp"
#include "stream/log.hpp"
#include "stream/transport.hpp"

namespace kinespec::room {

using tcp = boost::asio::ip::tcp;

Listener::Listener(boost::asio::io_context& io, const std::string& host_port, SharedState& state)
    : acceptor_(io), retry_(io), state_(state) {
  const auto hp = stream::parse_host_port(host_port);
  const tcp::endpoint ep(hp.address, hp.port);
  acceptor_.open(ep.protocol());
  acceptor_.set_option(boost::asio::socket_base::reuse_address(true));  // TCP TIME_WAIT only
  boost::beast::error_code ec;
  acceptor_.bind(ep, ec);
  if (ec)
    throw std::runtime_error(
        "--http " + host_port + ": cannot bind: " + ec.message() +
        (ec == boost::beast::errc::address_in_use ? " (choose another port)" : ""));
  acceptor_.listen();
}

std::vector<std::string> Listener::own_hosts() const {
  const auto bound = endpoint();
  const std::string port = std::to_string(bound.port());
  const std::string addr = bound.address().is_v6() ? "[" + bound.address().to_string() + "]"
                                                   : bound.address().to_string();
  std::vector<std::string> own = {addr + ":" + port};
  if (bound.address().is_loopback())
    own.insert(own.end(), {"localhost:" + port, "127.0.0.1:" + port, "[::1]:" + port});
  return own;
}

void Listener::accept() {
  acceptor_.async_accept([this](boost::beast::error_code ec, tcp::socket s) {
    if (!ec) {
      std::make_shared<HttpSession>(std::move(s), state_)->read();
      return accept();
    }
    if (!warned_)
      stream::log(stream::LogLevel::warn, "dashboard: cannot accept a connection (" + ec.message() +
                                              "); trying again every 100 ms");
    warned_ = true;
    retry_.expires_after(std::chrono::milliseconds(100));
    retry_.async_wait([this](boost::beast::error_code) { accept(); });
  });
}

}  // namespace kinespec::room
