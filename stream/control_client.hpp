#pragma once
/// \file control_client.hpp
/// The client side of a node's control socket (docs/control.md): one request at a time, each
/// with its own deadline. A request unanswered by then gives up its socket and the next one
/// opens a new one (ZeroMQ guide, "lazy pirate"): a REQ socket whose answer never comes cannot
/// send again, and a node that restarted is reached again without restarting the client.

#include <chrono>
#include <memory>
#include <optional>
#include <string>
#include <vector>
#include <zmq.hpp>

#include "curve.hpp"

namespace kinespec::stream {

class ControlClient {
 public:
  /// Nothing connects before the first send(). Checks the endpoint (std::invalid_argument).
  ControlClient(zmq::context_t& ctx, std::string endpoint, CurveClient curve);

  struct Reply {
    bool ok = false;        ///< the node did it ("ok")
    bool answered = false;  ///< the node answered (ok, or refused saying why in `text`)
    std::string text;       ///< its answer, or why there is none
  };

  /// Sends one request (its parts); false, and nothing sent, while another waits for its answer.
  bool send(const std::vector<std::string>& request, std::chrono::milliseconds timeout);
  /// The answer to the request in flight once it is there (waiting up to `wait` for it); a Reply
  /// saying the node did not answer once its deadline has passed; nothing while it is still
  /// awaited or when none is in flight.
  std::optional<Reply> poll(std::chrono::milliseconds wait = std::chrono::milliseconds(0));
  [[nodiscard]] bool busy() const noexcept { return busy_; }
  [[nodiscard]] const std::string& endpoint() const noexcept { return endpoint_; }

 private:
  zmq::context_t& ctx_;
  std::string endpoint_;
  CurveClient curve_;
  std::unique_ptr<zmq::socket_t> req_;
  bool busy_ = false;
  std::chrono::steady_clock::time_point deadline_;
  std::chrono::milliseconds timeout_{0};
};

}  // namespace kinespec::stream
