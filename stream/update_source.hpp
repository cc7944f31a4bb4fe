#pragma once
/// \file update_source.hpp
/// What nodes publish, as their readers take it: the updates and status messages of one node's
/// ZeroMQ PUB, or of every node on a NATS server (docs/nats.md), one (topic, body) at a time.
/// `kinespec subscribe`, the dashboard's reader and the load tool read through it.

#include <chrono>
#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <zmq.hpp>

#include "curve.hpp"
#include "nats.hpp"

namespace kinespec::stream {

struct UpdateSourceOptions {
  std::string endpoint;       ///< a node's PUB (ZeroMQ), read when nats_url is empty
  CurveClient curve;          ///< (ZeroMQ) CURVE keys, when the node asks for them
  std::string stream_prefix;  ///< (ZeroMQ) only the updates of streams whose id starts so
  int rcvhwm = 100000;        ///< (ZeroMQ) messages queued before ZeroMQ drops; 0: no limit
  int rcvbuf = -1;            ///< (ZeroMQ) the socket's kernel buffer, bytes; -1: the system's
  std::string nats_url;       ///< every node's updates on this NATS server instead
  nats::Credentials nats_credentials;  ///< (NATS) how this reader proves who it is
  std::string client_name = "kinespec";  ///< (NATS) in the server's list of connections
};

class UpdateSource {
 public:
  /// Subscribes to updates and status messages. Throws what the connection throws, naming the
  /// endpoint or the server.
  explicit UpdateSource(const UpdateSourceOptions& options);
  ~UpdateSource();
  UpdateSource(const UpdateSource&) = delete;
  UpdateSource& operator=(const UpdateSource&) = delete;

  /// The next message, its topic ("f/<stream>" or "status") and body, valid until the next
  /// call. The first of a round (`first`) is waited for up to `wait`; the others are taken
  /// only if they are there. False: none came (or a signal ended the wait).
  bool next(bool first, std::chrono::milliseconds wait, std::string_view& topic,
            std::string_view& body);

 private:
  zmq::context_t ctx_{1};
  zmq::socket_t sub_{ctx_, zmq::socket_type::sub};
  zmq::message_t topic_msg_, body_msg_;
  std::unique_ptr<nats::Connection> nats_;
  std::unique_ptr<nats::UpdateReader> reader_;  // (destroyed before the connection)
  std::string topic_s_, body_s_;
};

}  // namespace kinespec::stream
