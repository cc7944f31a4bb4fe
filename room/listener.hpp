#pragma once
/// \file listener.hpp
/// The dashboard's HTTP port: accepts connections and gives each to an HttpSession. When
/// accepting fails (out of descriptors: EMFILE) the next attempt would fail alike at once, so
/// it waits 100 ms between attempts instead of spinning, and says so once.

#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/steady_timer.hpp>
#include <string>
#include <utility>  // before Asio: boost 1.74 uses std::exchange without it
#include <vector>

namespace kinespec::room {

class SharedState;

class Listener {
 public:
  /// Binds HOST:PORT (port 0 picks one). Throws std::runtime_error / std::invalid_argument
  /// naming it.
  Listener(boost::asio::io_context& io, const std::string& host_port, SharedState& state);
  /// Accepts until the io_context stops.
  void accept();
  [[nodiscard]] boost::asio::ip::tcp::endpoint endpoint() const {
    return acceptor_.local_endpoint();
  }
  /// The Host values that name this port: ADDRESS:PORT, and for a loopback address also
  /// localhost, 127.0.0.1 and [::1] with the port.
  [[nodiscard]] std::vector<std::string> own_hosts() const;

 private:
  boost::asio::ip::tcp::acceptor acceptor_;
  boost::asio::steady_timer retry_;
  SharedState& state_;
  bool warned_ = false;
};

}  // namespace kinespec::room
