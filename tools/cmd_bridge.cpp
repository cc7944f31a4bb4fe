// kinespec bridge: a capture system's live skeletons as kinespec streams. See kBridgeUsage.
#include <cstdio>

#include "bridge/qtm_bridge.hpp"
#include "commands.hpp"
#include "live_options.hpp"
#include "signals.hpp"
#include "stream/log.hpp"

namespace kinespec::tools {

const std::string kBridgeUsage =
    std::string(
        R"(usage: kinespec bridge qtm --host HOST [--port PORT] (--udp HOST:PORT | --zmq ENDPOINT)
                       [--udp-key FILE | --curve-server FILE --curve-key FILE]
                       [--id-prefix P] [--body-height M] [--duration S] [--quiet]

Takes the skeletons a capture system streams and sends each to a node as a kinespec stream
(description, frames), the way replay does: the node learns no vendor format.

qtm: Qualisys Track Manager's real-time protocol (version 1.25, TCP, little-endian port: QTM's
base port + 1, 22223 by default). Reads the frame rate and the skeleton definitions, then
streams every frame's skeleton component. Each skeleton becomes stream P<skeleton name>, its
segments the joints (parents first), positions converted from millimetres, Z up to metres,
Y up; the Hips segment's orientation is the root orientation; sequence numbers are QTM's frame
numbers, capture times QTM's timestamps (on this machine's clock from the first frame). Every
connection is a new session; when QTM closes, restarts or cannot be reached, the bridge connects
again every second.

  --host HOST           the machine QTM runs on
  --port PORT           its little-endian RT port (default 22223)
  --udp HOST:PORT       send UDP datagrams (a node's --udp)
  --zmq ENDPOINT        ZeroMQ PUSH to a node's --zmq-pull
  --udp-key FILE        sign every datagram with the first key of FILE (a node's --udp-key)
  --id-prefix P         stream id = P + skeleton name (default none)
  --body-height M       standing height in metres for every skeleton (default: from each
                        skeleton's first frame: its extent along the up axis plus its head
                        segment's length)
  --duration S          stop after S seconds (default: until SIGINT/SIGTERM)
  --quiet               no status line

Prints a status line a second: connections, skeletons, frames sent and refused, packets dropped,
the latency it adds to each frame (its packet's arrival to the frame sent: p50, p99, max over the
last second and over the whole run).
)") +
    kCurveClientHelp;

int cmd_bridge(cli::Args& args) {
  const auto pos = args.positionals_raw();
  if (pos.empty() || pos[0] != "qtm")
    throw cli::UsageError("expected a system: kinespec bridge qtm --host HOST ...");
  bridge::QtmBridgeConfig cfg;
  cfg.host = args.required("host");
  const long port = args.integer_or("port", bridge::QtmBridgeConfig{}.port);
  if (port < 1 || port > 65535) throw cli::UsageError("--port must be 1..65535");
  cfg.port = std::uint16_t(port);
  cfg.id_prefix = args.value_or("id-prefix", "");
  cfg.body_height_m = args.number_or("body-height", 0.0);
  if (cfg.body_height_m < 0) throw cli::UsageError("--body-height must be > 0");
  const double duration = args.number_or("duration", -1.0);
  const bool quiet = args.flag("quiet");
  const auto udp = args.value("udp");
  const auto zmq_push = args.value("zmq");
  const auto key_file = args.value("udp-key");
  const stream::CurveClient curve = parse_curve_client(args);
  if (int(bool(udp)) + int(bool(zmq_push)) != 1) throw cli::UsageError("give one of --udp, --zmq");
  if (key_file && !udp) throw cli::UsageError("--udp-key signs UDP datagrams: give --udp");
  if (curve.enabled() && !zmq_push) throw cli::UsageError("--curve-server is for --zmq");
  if (args.positionals().size() != 1) throw cli::UsageError("expected one system (qtm)");
  zmq::context_t ctx(1);
  stream::DatagramKeys keys;
  if (key_file) keys = stream::DatagramKeys::load(*key_file);
  auto sink = udp ? stream::make_udp_sink(*udp, std::move(keys))
                  : stream::make_zmq_push_sink(ctx, *zmq_push, curve);
  install_stop_handlers();
  std::thread timer = stop_after(duration);
  if (!quiet)
    std::fprintf(stderr, "bridge: QTM at %s:%u -> %s\n", cfg.host.c_str(), unsigned(cfg.port),
                 sink->describe().c_str());
  bridge::BridgeCounters last;
  bridge::run_qtm_bridge(cfg, *sink, stop_requested(), [&](const bridge::BridgeCounters& c) {
    last = c;
    if (quiet) return;
    std::fprintf(stderr,
                 "bridge: %llu connection(s), %u skeletons, %llu frames sent, %llu refused, "
                 "%llu packets dropped, %llu frames not convertible, latency p50 %u us p99 %u us "
                 "max %u us (whole run: p50 %u p99 %u max %u)\n",
                 (unsigned long long)c.connections, c.skeletons, (unsigned long long)c.frames_sent,
                 (unsigned long long)c.not_sent, (unsigned long long)c.bad_packets,
                 (unsigned long long)c.bad_frames, c.latency_p50_us, c.latency_p99_us,
                 c.latency_max_us, c.run_latency_p50_us, c.run_latency_p99_us,
                 c.run_latency_max_us);
  });
  if (timer.joinable()) timer.join();
  return 0;
}

}  // namespace kinespec::tools
