// kinespec bridge: a capture system's live skeletons as kinespec streams. See kBridgeUsage.
#include <cstdio>

#include "bridge/natnet_bridge.hpp"
#include "bridge/qtm_bridge.hpp"
#include "commands.hpp"
#include "live_options.hpp"
#include "signals.hpp"
#include "stream/log.hpp"
#include "nats_options.hpp"
#include "sink_options.hpp"
#include "stream/nats.hpp"

namespace kinespec::tools {

const std::string kBridgeUsage =
    std::string(
        R"(usage: kinespec bridge qtm --host HOST [--port PORT] (--udp HOST:PORT | --zmq ENDPOINT | --nats URL) [...]
       kinespec bridge natnet --server HOST [--multicast ADDR | --unicast] [--rate-hz R] [--bind ADDR]
                              (--udp HOST:PORT | --zmq ENDPOINT | --nats URL) [...]
common: [--udp-key FILE | --curve-server FILE --curve-key FILE] [--id-prefix P]
        [--body-height M] [--duration S] [--quiet]

Takes the skeletons a capture system streams and sends each to a node as a kinespec stream
(description, frames), the way replay does: the node learns no vendor format. Each skeleton
becomes stream P<skeleton name>, its segments the joints (parents first), positions in metres
with Y up, the root segment's orientation the root orientation, sequence numbers the system's
frame numbers, capture times its timestamps (on this machine's clock from the first frame).
Every connection is a new session, and so are frame numbers that go back; when the system
closes, restarts or cannot be reached, the bridge connects again every second.

qtm: Qualisys Track Manager's real-time protocol (version 1.25, TCP, little-endian port: QTM's
base port + 1, 22223 by default). Reads the frame rate and the skeleton definitions, then
streams every frame's skeleton component as Skeleton:global (world coordinates); from a QTM
that refuses it, Skeleton (local) composed into world positions. Millimetres, Z up -> metres,
Y up.
  --host HOST           the machine QTM runs on
  --port PORT           its little-endian RT port (default 22223)

natnet: OptiTrack Motive's NatNet 3.x (Motive 2.x) over UDP: NAT_CONNECT to the command port,
the data descriptions (skeletons; Motive's bone names without their skeleton-name prefix),
frames from the data port. Metres, Y up, as Motive streams them; Motive must stream skeletons
in global coordinates.
  --server HOST         the machine Motive runs on
  --command-port PORT   its command port (default 1510)
  --data-port PORT      the data port (default 1511)
  --multicast ADDR      the multicast group Motive streams to (default 239.255.42.99)
  --unicast             frames sent to this client (on the data port and the command socket)
  --rate-hz R           Motive's frame rate (default 120; NatNet 3 does not say it: the bridge
                        warns when the frames' timestamps disagree)
  --bind ADDR           this machine's IPv4 address to take the frames on (and join the group
                        on); default: the interface that routes to --server. Datagrams from
                        any address but the server's are dropped and counted either way

  --udp HOST:PORT       send UDP datagrams (a node's --udp)
  --zmq ENDPOINT        ZeroMQ PUSH to a node's --zmq-pull
  --nats URL            publish on a NATS server, each skeleton on
                        kinespec.frames.<sender>.<stream> (docs/nats.md)
)") + kNatsCredentialsHelp + R"(  --udp-key FILE        sign every datagram with the first key of FILE (a node's --udp-key)
  --id-prefix P         stream id = P + skeleton name (default none)
  --body-height M       standing height in metres for every skeleton (default: from each
                        skeleton's first frame: its extent along the up axis plus its head
                        segment's length)
  --duration S          stop after S seconds (default: until SIGINT/SIGTERM)
  --quiet               no status line

Prints a status line a second: connections, skeletons, frames sent and refused, packets dropped,
the latency it adds to each frame (its packet's arrival to the frame sent: p50, p99, max over the
last second and over the whole run), and where the protocol reports it (NatNet) the capture
system's own latency from mid-exposure to transmission.
)" + kCurveClientHelp;

namespace {

std::uint16_t port_option(cli::Args& args, const char* name, long dflt) {
  const long p = args.integer_or(name, dflt);
  if (p < 0 || p > 65535) throw cli::UsageError(std::string("--") + name + " must be 0..65535");
  return std::uint16_t(p);
}

bridge::NatNetBridgeConfig natnet_config(cli::Args& args) {
  bridge::NatNetBridgeConfig natnet;
  natnet.server = args.required("server");
  natnet.command_port = port_option(args, "command-port", natnet.command_port);
  natnet.data_port = port_option(args, "data-port", natnet.data_port);
  const auto group = args.value("multicast");
  const bool unicast = args.flag("unicast");
  if (group && unicast) throw cli::UsageError("give --multicast or --unicast, not both");
  natnet.multicast = unicast ? "" : group.value_or(natnet.multicast);
  natnet.bind = args.value_or("bind", "");
  natnet.rate_hz = args.number_or("rate-hz", natnet.rate_hz);
  if (!(natnet.rate_hz > 0 && natnet.rate_hz <= 10000))
    throw cli::UsageError("--rate-hz must be in (0, 10000]");
  return natnet;
}

/// The status line a second (bridge_counters.hpp).
void print_status(const bridge::BridgeCounters& c) {
  std::fprintf(
      stderr,
      "bridge: %llu connection(s), %u skeletons, %llu frames sent, %llu refused, "
      "%llu packets dropped, %llu frames not convertible, %llu out of order, latency p50 %u us "
      "p99 %u us max %u us (whole run: p50 %u p99 %u max %u)%s\n",
      (unsigned long long)c.connections, c.skeletons, (unsigned long long)c.frames_sent,
      (unsigned long long)c.not_sent, (unsigned long long)c.bad_packets,
      (unsigned long long)c.bad_frames, (unsigned long long)c.out_of_order, c.latency_p50_us,
      c.latency_p99_us, c.latency_max_us, c.run_latency_p50_us, c.run_latency_p99_us,
      c.run_latency_max_us,
      c.has_system_latency
          ? (", system latency p50 " + std::to_string(c.system_latency_p50_us) + " us").c_str()
          : "");
}

}  // namespace

int cmd_bridge(cli::Args& args) {
  const auto pos = args.positionals_raw();
  const std::string system = pos.empty() ? "" : pos[0];
  if (system != "qtm" && system != "natnet")
    throw cli::UsageError("expected a system: kinespec bridge qtm|natnet ...");
  const std::string id_prefix = args.value_or("id-prefix", "");
  const double body_height = args.number_or("body-height", 0.0);
  if (body_height < 0) throw cli::UsageError("--body-height must be > 0");
  bridge::QtmBridgeConfig qtm;
  bridge::NatNetBridgeConfig natnet;
  if (system == "qtm") {
    qtm.host = args.required("host");
    qtm.port = port_option(args, "port", qtm.port);
    qtm.id_prefix = id_prefix;
    qtm.body_height_m = body_height;
  } else {
    natnet = natnet_config(args);
    natnet.id_prefix = id_prefix;
    natnet.body_height_m = body_height;
  }
  const double duration = args.number_or("duration", -1.0);
  const bool quiet = args.flag("quiet");
  const SinkOptions to = SinkOptions::parse(args, false);
  if (args.positionals().size() != 1) throw cli::UsageError("expected one system (qtm, natnet)");
  to.check();
  zmq::context_t ctx(1);
  const std::unique_ptr<stream::Sink> sink = to.open(ctx, "kinespec bridge");
  install_stop_handlers();
  std::jthread timer = stop_after(duration);
  const auto status = [quiet](const bridge::BridgeCounters& c) {
    if (!quiet) print_status(c);
  };
  if (system == "qtm") {
    if (!quiet)
      std::fprintf(stderr, "bridge: QTM at %s:%u -> %s\n", qtm.host.c_str(), unsigned(qtm.port),
                   sink->describe().c_str());
    bridge::run_qtm_bridge(qtm, *sink, stop_requested(), status);
  } else {
    if (!quiet)
      std::fprintf(stderr, "bridge: NatNet server %s:%u, frames %s port %u -> %s\n",
                   natnet.server.c_str(), unsigned(natnet.command_port),
                   natnet.multicast.empty() ? "unicast on" : ("from " + natnet.multicast).c_str(),
                   unsigned(natnet.data_port), sink->describe().c_str());
    bridge::run_natnet_bridge(natnet, *sink, stop_requested(), status);
  }
  if (timer.joinable()) timer.join();
  return 0;
}

}  // namespace kinespec::tools
