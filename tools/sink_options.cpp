#include "sink_options.hpp"

#include "stream/datagram_keys.hpp"
#include "stream/nats.hpp"

namespace kinespec::tools {

SinkOptions SinkOptions::parse(cli::Args& args, bool pub) {
  SinkOptions o;
  o.pub_allowed = pub;
  o.udp = args.value("udp");
  o.zmq_push = args.value("zmq");
  if (pub) o.zmq_pub = args.value("zmq-pub");
  o.nats = parse_nats_options(args);
  o.key_file = args.value("udp-key");
  o.curve = parse_curve_client(args);
  if (o.curve.enabled() && !o.zmq_push) throw cli::UsageError("--curve-server is for --zmq");
  return o;
}

void SinkOptions::check() const {
  if (int(bool(udp)) + int(bool(zmq_push)) + int(bool(zmq_pub)) + int(!nats.urls.empty()) != 1)
    throw cli::UsageError(pub_allowed ? "give exactly one of --udp, --zmq, --zmq-pub, --nats"
                                      : "give one of --udp, --zmq, --nats");
  if (key_file && !udp) throw cli::UsageError("--udp-key signs UDP datagrams: give --udp");
}

std::unique_ptr<stream::Sink> SinkOptions::open(zmq::context_t& ctx,
                                                const std::string& client) const {
  if (udp) {
    stream::DatagramKeys keys;
    if (key_file) keys = stream::DatagramKeys::load(*key_file);
    return stream::make_udp_sink(*udp, std::move(keys));
  }
  if (zmq_push) return stream::make_zmq_push_sink(ctx, *zmq_push, curve);
  if (zmq_pub) return stream::make_zmq_pub_sink(ctx, *zmq_pub);
  return stream::nats::make_nats_sink(nats.urls, client, nats.credentials);
}

}  // namespace kinespec::tools
