#pragma once
/// \file inputs.hpp
/// Where a node's messages come from: UDP sockets (through SignedDatagrams with --udp-key),
/// ZeroMQ PULL (bound) and SUB (connected) sockets, and any other input added (NATS), each
/// with the limits that keep a peer from making it hold more than it should (a PULL peer's
/// 300 MiB messages are refused by ZeroMQ before they are buffered). The node and `kinespec
/// record` take their inputs through one InputSet, so they guard alike. Polled as the first
/// items of the owner's stream::Poller, in the order added. The owner's thread.

#include <functional>
#include <memory>
#include <string>
#include <vector>
#include <zmq.hpp>

#include "signed_input.hpp"
#include "stream/transport.hpp"

namespace kinespec::node {

struct InputOptions {
  std::vector<std::string> udp;       ///< HOST:PORT to bind
  std::vector<std::string> zmq_pull;  ///< endpoints to bind a PULL to
  std::vector<std::string> zmq_sub;   ///< endpoints to connect a SUB to (all topics)
  int udp_buffer_bytes = stream::UdpReceiver::kDefaultReceiveBufferBytes;  ///< per UDP socket
  std::string udp_key_file;  ///< set: UDP datagrams must be signed (SignedDatagrams)
};

class InputSet {
 public:
  /// Binds a PULL socket to an endpoint and returns the endpoint bound: the node's makes it a
  /// CURVE server on its allow-list where keys are on, and warns of one reachable from other
  /// machines; the default binds it as it is.
  using BindPull = std::function<std::string(zmq::socket_t&, const std::string& endpoint)>;
  /// Opens every input of `options`; each message goes to `take` (UDP ones through the
  /// signature check first). Throws std::runtime_error naming an endpoint that cannot be
  /// opened, or a key file that cannot be used.
  InputSet(zmq::context_t& ctx, const InputOptions& options, stream::MessageInput::Take take,
           const BindPull& bind_pull = {});
  /// Another input (NATS), taking its messages to the same `take`.
  void add(std::unique_ptr<stream::MessageInput> input);

  [[nodiscard]] std::size_t size() const noexcept { return inputs_.size(); }
  [[nodiscard]] zmq::pollitem_t poll_item(std::size_t i) { return inputs_[i]->poll_item(); }
  /// Takes what the inputs found ready at the poller's last wait (its items 0..size()-1): a
  /// bounded batch each, so none starves the others.
  void receive(const stream::Poller& poller);
  /// After the round's output is written (NATS: what the round published).
  void end_round();

  [[nodiscard]] std::vector<std::string> udp_endpoints() const;
  [[nodiscard]] const std::vector<std::string>& pull_endpoints() const noexcept {
    return pull_endpoints_;
  }
  [[nodiscard]] const SignedDatagrams& signed_datagrams() const noexcept { return signed_; }

 private:
  void open_udp(const InputOptions& o);
  std::vector<std::unique_ptr<stream::MessageInput>> inputs_;
  std::vector<stream::MessageInput::Take> takes_;  // one per input
  std::vector<stream::UdpReceiver*> udp_;         // (the UDP inputs' receivers)
  std::vector<std::string> pull_endpoints_;
  SignedDatagrams signed_;
  stream::MessageInput::Take take_;
};

}  // namespace kinespec::node
