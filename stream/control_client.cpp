#include "control_client.hpp"

#include <cstdio>
#include <zmq_addon.hpp>

#include "transport.hpp"

namespace kinespec::stream {

ControlClient::ControlClient(zmq::context_t& ctx, std::string endpoint, CurveClient curve)
    : ctx_(ctx), endpoint_(std::move(endpoint)), curve_(std::move(curve)) {
  check_zmq_endpoint(endpoint_);
}

bool ControlClient::send(const std::vector<std::string>& request,
                         std::chrono::milliseconds timeout) {
  if (busy_) return false;
  if (!req_) {
    req_ = std::make_unique<zmq::socket_t>(ctx_, zmq::socket_type::req);
    req_->set(zmq::sockopt::linger, 0);
    make_curve_client(*req_, curve_);
    connect_socket(*req_, endpoint_);
  }
  std::vector<zmq::const_buffer> parts;
  for (const auto& r : request) parts.push_back(zmq::buffer(r));
  (void)zmq::send_multipart(*req_, parts);  // queued until connected
  busy_ = true;
  timeout_ = timeout;
  deadline_ = std::chrono::steady_clock::now() + timeout;
  return true;
}

std::optional<ControlClient::Reply> ControlClient::poll(std::chrono::milliseconds wait) {
  if (!busy_) return std::nullopt;
  const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
      deadline_ - std::chrono::steady_clock::now());
  zmq::pollitem_t item{req_->handle(), 0, ZMQ_POLLIN, 0};
  const auto w = std::max(std::chrono::milliseconds(0), std::min(wait, left));
  if (zmq::poll(&item, 1, w) > 0) {
    std::vector<zmq::message_t> reply;
    (void)zmq::recv_multipart(*req_, std::back_inserter(reply));
    busy_ = false;
    if (reply.size() != 2)
      return Reply{false, false,
                   endpoint_ + " answered with " + std::to_string(reply.size()) +
                       " parts, not 2: not a node's control socket?"};
    return Reply{reply[0].to_string() == "ok", true, reply[1].to_string()};
  }
  if (std::chrono::steady_clock::now() < deadline_) return std::nullopt;
  req_.reset();  // its answer may never come: the next request gets a new socket
  busy_ = false;
  char within[32];
  std::snprintf(within, sizeof within, "%g", double(timeout_.count()) / 1000);
  return Reply{
      false, false,
      "no answer from " + endpoint_ + " within " + within +
          " s: is a node running with --control " + endpoint_ + "?" +
          (curve_.enabled() ? " (with CURVE: is this client's key on its allow-list?)" : "")};
}

}  // namespace kinespec::stream
