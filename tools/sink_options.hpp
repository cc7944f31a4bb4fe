#pragma once
/// \file sink_options.hpp
/// Where a sender's messages go (replay, bridge): one of --udp HOST:PORT (signed with
/// --udp-key), --zmq ENDPOINT (PUSH, CURVE with --curve-server/--curve-key), --zmq-pub ENDPOINT
/// (replay only) or --nats URL with its credentials. One parser for both, so they refuse alike.
#include <memory>
#include <optional>
#include <string>
#include <zmq.hpp>

#include "cli.hpp"
#include "live_options.hpp"
#include "nats_options.hpp"
#include "stream/transport.hpp"

namespace kinespec::tools {

struct SinkOptions {
  std::optional<std::string> udp, zmq_push, zmq_pub, key_file;
  NatsOptions nats;
  stream::CurveClient curve;
  bool pub_allowed = false;

  /// `pub`: --zmq-pub is one of the choices (a sender that binds a PUB).
  static SinkOptions parse(cli::Args& args, bool pub);
  /// Exactly one destination, and the options that go with it (after args are read).
  void check() const;
  /// The sink, connected (or bound) as the options say; `client` names it to a NATS server.
  [[nodiscard]] std::unique_ptr<stream::Sink> open(zmq::context_t& ctx,
                                                   const std::string& client) const;
};

}  // namespace kinespec::tools
