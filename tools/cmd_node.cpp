#include <cstdio>
#include <iostream>
#include <thread>

#include "commands.hpp"
#include "live_options.hpp"
#include "nats_options.hpp"
#include "resources.hpp"
#include "signals.hpp"
#include "stream/log.hpp"
#include "node/node.hpp"

namespace kinespec::tools {

const std::string kNodeUsage =
    std::string(
        R"(usage: kinespec node [--udp HOST:PORT]... [--zmq-sub ENDPOINT]... [--zmq-pull ENDPOINT]...
                     [--pub ENDPOINT] [--model FILE] [pipeline options] [--config FILE]

Receives skeleton frames of many performers (proto/README.md), keeps a causal pipeline per
performer and publishes rolling q1 / qc with the nearest motion category over ZeroMQ PUB:
topic "f/<stream_id>" (FeatureUpdate) per update, topic "status" (NodeStatus) every second.
With no input option it listens on --udp 127.0.0.1:45454.

Inputs and outputs:
  --udp HOST:PORT       bind a UDP socket (repeatable)
  --zmq-sub ENDPOINT    connect a SUB socket to a sender's PUB (repeatable)
  --zmq-pull ENDPOINT   bind a PULL socket for senders' PUSH (repeatable)
  --pub ENDPOINT        bind the PUB socket (default tcp://127.0.0.1:45455)
  --nats URL            also take frames from a NATS server (nats://HOST:PORT, or several
                        comma-separated: a cluster) and publish there instead of on --pub
                        (unless --pub is given too): updates on kinespec.f.<stream>, status
                        on kinespec.status.<name>. Frames come from the partitions this node
                        holds: leased through the server's JetStream (a node that dies is
                        replaced by the others within --lease-ttl-s), or --nats-own
                        (docs/nats.md)
  --name NAME           this node's name among the nodes of a NATS (default: host-pid)
)") + kNatsCredentialsHelp + R"(
  --nats-partitions N   partitions of the server's mapping (default 16, as docs/nats/*.conf)
  --nats-own LIST       take these partitions without leases (e.g. 0-7,12; no JetStream)
  --lease-ttl-s T       a lease not renewed for T s lapses (default 2)
  --lease-replicas R    replicas of the lease bucket when this node creates it (default 1;
                        3 in a cluster of three, so a server's loss keeps the leases)
  --pub-hwm N           updates queued per subscriber before ZeroMQ drops for it (default 10000)
  --udp-buffer-mb M     kernel receive buffer per UDP socket (default 32: ~0.85 s of 500
                        performers at 120 Hz, which rides out a stall of the node); beyond
                        net.core.rmem_max only with CAP_NET_ADMIN (a warning says what it got)
  --print-endpoints     print the bound endpoints on stdout at start (for scripts using port 0)
  --record FILE.kspec   also record every message taken in, exactly as received, in the format
                        of kinespec record (replayable with kinespec replay): monitor and record
                        a rehearsal on one port; a failing write (a full disk) never stops the
                        analysis: it is retried every 5 s and shown in the status

Access (docs/security.md):
  --udp-key FILE        take only UDP datagrams signed with a key of FILE (kinespec keygen
                        --udp-key; senders: kinespec replay --udp-key); others are dropped and
                        counted as unauthenticated
  --curve-key FILE      encrypt and authenticate the PUB output and the --zmq-pull inputs with
                        ZeroMQ CURVE, this node's secret key (kinespec keygen --curve); needs
                        --curve-allow. Clients: --curve-server BASE.pub --curve-key THEIRS.key
  --curve-allow FILE    client public keys that may connect, one per line (repeatable); any
                        other client is refused in the handshake and logged
A node on an address other machines can reach, without these, warns at start.

Control:
  --control ENDPOINT    take commands on a ZeroMQ socket bound there (e.g.
                        tcp://127.0.0.1:45457): a new model while the streams go on, the one
                        before it back (kinespec model load | show | rollback). Its streams then
                        compute every embedding part, so any model can be switched to; with
                        --curve-key it takes only allow-listed clients (docs/control.md)
  --teach DIR           live teaching (with --control): examples of the room's own movements
                        marked on the live streams (kinespec model example | stop, or the
                        dashboard) are kept in the session folder DIR as they arrived (a
                        .kspec with its .ranges.tsv), and `train` makes a model of them that
                        the node switches to at once (docs/control.md, "Teaching")

Model and pipeline:
  --model FILE          category model (default: the shipped )" +
    default_model_path() + R"()
)" + kPipelineHelp +
    R"(
Streams:
  --stream-timeout-s T  close a stream silent for T seconds (default 5)
  --max-streams N       refuse streams beyond N (default 1024)

Operation:
  --config FILE         read options from FILE (`key = value` per line); the command line wins
  --log-level L         error | warn | info (default) | debug, to stderr
  --duration S          stop by itself after S seconds (default: run until SIGINT/SIGTERM)
  --max-delay-us U      latency budget at light load (up to 20000 frames/s): after a round
                        that took frames, wait until U microseconds after it began, then take,
                        analyse and publish what arrived meanwhile as one batch (default 2000:
                        at 50 performers x 120 Hz a third of the CPU, ~1.3 ms more latency at
                        p50; every frame keeps its arrival time). 0: a round per wake-up
  --publish-hz R        publish each stream's update at most R times a second (default 0:
                        every update), and whenever its label changes: the others are
                        analysed and labelled, not sent (a dashboard drawing at 30 Hz needs a
                        quarter of a 120 Hz stream's updates)
  --coalesce-us U       under load (> 20000 frames/s), hand updates to ZeroMQ in batches of up
                        to 64 or U microseconds (default 200; 0 sends each at once)
  --status-interval-s T status message period in seconds (default 1)
  --colocate auto|off   auto (default): while the node is light (under 10000 frames/s for a
                        second), its receiving thread and ZeroMQ's I/O thread run on one CPU,
                        the one it is on, until the load passes 20000 frames/s or another
                        program waits for that CPU (then not for 30 s): at 50 performers x 120
                        Hz 6-20% less CPU on a 2-core VM. off: left to the scheduler
  --threads N           threads that share the streams, spread by stream id (default 2): the
                        receiving thread runs one share, and the others too while they are
                        small; a worker thread runs its share when a round brings 16 or more
                        messages for it (a backlog, a burst). 1: all on the receiving thread

SIGINT/SIGTERM: stops ingest, publishes an 'ended' update for every stream and a last status,
and exits 0 within a second.
)";

namespace {

/// "0-7,12" -> 0..7, 12.
std::vector<unsigned> parse_partition_list(const std::string& text) {
  std::vector<unsigned> out;
  std::size_t at = 0;
  while (at <= text.size()) {
    const std::size_t comma = std::min(text.find(',', at), text.size());
    const std::string item = text.substr(at, comma - at);
    unsigned a = 0, b = 0;
    char dash = 0;
    int used = 0;
    const int n = std::sscanf(item.c_str(), "%u%n%c%u%n", &a, &used, &dash, &b, &used);
    const bool one = n == 1, range = n == 3 && dash == '-' && a <= b;
    if (item.empty() || !(one || range) || std::size_t(used) != item.size())
      throw cli::UsageError("--nats-own: '" + item + "' is not N or N-M (e.g. 0-7,12)");
    for (unsigned p = a; p <= (range ? b : a); ++p) out.push_back(p);
    at = comma + 1;
  }
  return out;
}

void parse_nats_node_options(cli::Args& args, node::NodeConfig& cfg) {
  cfg.node_name = args.value_or("name", "");
  const auto parts = args.integer_or("nats-partitions", cfg.nats_partitions);
  if (parts < 1 || parts > 100000) throw cli::UsageError("--nats-partitions must be 1..100000");
  cfg.nats_partitions = unsigned(parts);
  if (const auto own = args.value("nats-own")) cfg.nats_own = parse_partition_list(*own);
  cfg.lease_ttl_s = args.number_or("lease-ttl-s", cfg.lease_ttl_s);
  if (!(cfg.lease_ttl_s >= 0.5 && cfg.lease_ttl_s <= 3600))
    throw cli::UsageError("--lease-ttl-s must be 0.5..3600");
  const auto replicas = args.integer_or("lease-replicas", cfg.lease_replicas);
  if (replicas < 1 || replicas > 5) throw cli::UsageError("--lease-replicas must be 1..5");
  cfg.lease_replicas = int(replicas);
  if (cfg.nats.empty() && (!cfg.node_name.empty() || !cfg.nats_own.empty()))
    throw cli::UsageError("--name and --nats-own are for --nats");
}

/// The node's settings from the command line (and --config), checked.
node::NodeConfig node_config(cli::Args& args) {
  node::NodeConfig cfg;
  cfg.udp = args.values("udp");
  cfg.zmq_sub = args.values("zmq-sub");
  cfg.zmq_pull = args.values("zmq-pull");
  const NatsOptions nats = parse_nats_options(args);
  cfg.nats = nats.urls;
  cfg.nats_credentials = nats.credentials;
  if (cfg.udp.empty() && cfg.zmq_sub.empty() && cfg.zmq_pull.empty() && cfg.nats.empty())
    cfg.udp.push_back("127.0.0.1:45454");
  cfg.pub = args.value_or("pub", cfg.nats.empty() ? cfg.pub : "");
  parse_nats_node_options(args, cfg);
  cfg.record_path = args.value_or("record", "");
  cfg.control = args.value_or("control", "");
  cfg.teach_dir = args.value_or("teach", "");
  if (!cfg.teach_dir.empty() && cfg.control.empty())
    throw cli::UsageError("--teach needs --control ENDPOINT: the examples are marked through it");
  cfg.udp_key_file = args.value_or("udp-key", "");
  cfg.curve_key_file = args.value_or("curve-key", "");
  cfg.curve_allow = args.values("curve-allow");
  if (!cfg.curve_allow.empty() && cfg.curve_key_file.empty())
    throw cli::UsageError("--curve-allow needs --curve-key");
  cfg.pub_hwm = int(args.integer_or("pub-hwm", cfg.pub_hwm));
  const auto udp_buffer_mb = args.integer_or("udp-buffer-mb", cfg.udp_buffer_bytes >> 20);
  if (udp_buffer_mb < 1 || udp_buffer_mb > 1024)
    throw cli::UsageError("--udp-buffer-mb must be 1..1024");
  cfg.udp_buffer_bytes = int(udp_buffer_mb << 20);
  cfg.stream_timeout_s = args.number_or("stream-timeout-s", cfg.stream_timeout_s);
  const auto max_streams = args.integer_or("max-streams", 1024);
  if (max_streams < 1) throw cli::UsageError("--max-streams must be >= 1");
  cfg.max_streams = std::size_t(max_streams);
  if (!(cfg.stream_timeout_s > 0)) throw cli::UsageError("--stream-timeout-s must be > 0");
  cfg.status_interval_s = args.number_or("status-interval-s", 1.0);
  if (!(cfg.status_interval_s > 0)) throw cli::UsageError("--status-interval-s must be > 0");
  cfg.coalesce_us = args.number_or("coalesce-us", cfg.coalesce_us);
  cfg.max_delay_us = args.number_or("max-delay-us", cfg.max_delay_us);
  cfg.publish_hz = args.number_or("publish-hz", cfg.publish_hz);
  if (!(cfg.publish_hz >= 0 && cfg.publish_hz <= 10000))
    throw cli::UsageError("--publish-hz must be 0..10000");
  if (!(cfg.max_delay_us >= 0 && cfg.max_delay_us <= 100000))
    throw cli::UsageError("--max-delay-us must be 0..100000");
  const auto threads = args.integer_or("threads", cfg.threads);
  if (threads < 1 || threads > 64) throw cli::UsageError("--threads must be 1..64");
  cfg.threads = int(threads);
  if (cfg.coalesce_us < 0) throw cli::UsageError("--coalesce-us must be >= 0");
  const std::string colocate = args.value_or("colocate", "auto");
  if (colocate != "auto" && colocate != "off")
    throw cli::UsageError("--colocate must be auto or off, not '" + colocate + "'");
  cfg.colocate = colocate == "auto";
  return cfg;
}

/// Where the node listens and publishes: --print-endpoints on stdout, and the log's first line.
void announce(const node::Node& node, const node::NodeConfig& cfg, bool print_endpoints) {
  std::string where;
  for (const auto& u : node.udp_endpoints()) where += " " + u;
  for (const auto& p : node.pull_endpoints()) where += " zmq-pull " + p;
  for (const auto& s : cfg.zmq_sub) where += " zmq-sub " + s;
  const std::string nats = stream::nats::redacted(cfg.nats);
  if (!cfg.nats.empty()) where += " nats " + nats;
  const std::string out = node.pub_endpoint().empty() ? "nats " + nats
                          : cfg.nats.empty()          ? node.pub_endpoint()
                                                      : node.pub_endpoint() + " and nats";
  if (print_endpoints) {
    for (const auto& u : node.udp_endpoints()) std::printf("udp %s\n", u.substr(4).c_str());
    for (const auto& p : node.pull_endpoints()) std::printf("pull %s\n", p.c_str());
    if (!node.pub_endpoint().empty()) std::printf("pub %s\n", node.pub_endpoint().c_str());
    if (!cfg.control.empty()) std::printf("control %s\n", node.control_endpoint().c_str());
    if (!cfg.teach_dir.empty()) std::printf("teach %s\n", cfg.teach_dir.c_str());
    std::fflush(stdout);
  }
  stream::log(stream::LogLevel::info,
              "node: listening on" + where + ", publishing on " + out + ", model " +
                  node.model()->id +
                  (cfg.control.empty() ? "" : ", control on " + node.control_endpoint()) +
                  (cfg.record_path.empty() ? "" : ", recording to " + cfg.record_path));
}

/// The log's last lines: what went in and out, what was recorded and what was not.
void log_stopped(const node::Node& node, const node::NodeConfig& cfg) {
  const auto& c = node.counters();
  std::uint64_t dropped = 0;
  for (auto d : c.drops) dropped += d;
  stream::log(
      stream::LogLevel::info,
      "node: stopped; " + std::to_string(c.frames_in) + " frames in, " +
          std::to_string(c.updates_out) + " updates out, " + std::to_string(dropped) + " dropped" +
          (cfg.curve_key_file.empty()
               ? ""
               : ", " + std::to_string(node.clients_refused()) + " ZeroMQ clients refused"));
  if (const node::Recorder* r = node.recorder())
    stream::log(
        stream::LogLevel::info,
        "node: recorded " + std::to_string(r->recorded()) + " messages to " + cfg.record_path +
            (r->not_recorded() ? " (" + std::to_string(r->not_recorded()) +
                                     " that were no Envelope not recorded)"
                               : "") +
            (r->lost_records()
                 ? "; NOT recorded after a write failure: " + std::to_string(r->lost_records()) +
                       " messages, " + std::to_string(r->lost_bytes()) + " bytes"
                 : ""));
}

}  // namespace

int cmd_node(cli::Args& args) {
  args.load_config();
  node::NodeConfig cfg = node_config(args);
  const std::string model_path = args.value_or("model", default_model_path());
  stream::log_level() = stream::parse_log_level(args.value_or("log-level", "info"));
  const double duration = args.number_or("duration", -1);
  const bool print_endpoints = args.flag("print-endpoints");
  cfg.pipeline = parse_pipeline(args);
  args.finish();

  learn::Model model = learn::Model::load(model_path);
  install_stop_handlers();
  node::Node node(cfg, std::move(model));
  announce(node, cfg, print_endpoints);
  std::jthread timer = stop_after(duration);
  node.run(stop_requested());
  if (timer.joinable()) timer.join();
  log_stopped(node, cfg);
  return 0;
}

}  // namespace kinespec::tools
