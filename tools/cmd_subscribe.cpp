#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>

#include "commands.hpp"
#include "kinespec.pb.h"
#include "live_options.hpp"
#include "room/update_json.hpp"
#include "nats_options.hpp"
#include "signals.hpp"
#include "stream/transport.hpp"
#include "stream/update_source.hpp"
#include "stream/wire.hpp"

namespace kinespec::tools {

const std::string kSubscribeUsage =
    R"(usage: kinespec subscribe [ENDPOINT] [--stream PREFIX] [--json] [--count N] [--duration S]
                          [--curve-server FILE --curve-key FILE] [--nats URL]

Subscribes to a node's feature updates (default endpoint tcp://127.0.0.1:45455) and shows, per
performer, the label (smoothed) with its confidence, the runner-up, q1, qc, window fill and
latency (now minus the node's receive time of
the frame, so sender clocks do not matter). On a terminal the table is redrawn twice a second;
otherwise it is printed once a second.

  --stream PREFIX  only streams whose id starts with PREFIX
  --json           one JSON object per update per line: stream_id, seq, label, confidence,
                   runner_up, raw_label (the window's own label), q1, qc (null
                   when the spectrum is zero), window_fill, latency_us, capture_time_ns,
                   ended, end_reason, model (the id of the model that labelled it),
                   distances {category: distance}
  --count N        exit after N updates
  --duration S     exit after S seconds
  --nats URL       read every node's updates and status from a NATS server (nats://HOST:PORT,
                   or several comma-separated) instead of one node's ENDPOINT; a footer per
                   node whose status arrived in the last 5 s (by this machine's clock). A node
                   on another machine: the latency column includes the two clocks' offset
)" + std::string(kNatsCredentialsHelp) + kCurveClientHelp +
    R"(
Says on stderr when nothing has arrived for 2 s; exits 1 if nothing ever arrived.
)";

namespace {
struct Row {
  std::string label, runner_up;
  double confidence = 0;
  double q1 = 0, qc = 0, fill = 0, latency_us = 0;
  std::uint64_t updates = 0, seq = 0;
  bool ended = false;
  std::string end_reason;
};

void print_status(const wire::NodeStatus& st);

/// A node's last status and when this reader received it (its own clock: the node's time_ns
/// comes from another machine's clock over NATS).
struct HeardStatus {
  wire::NodeStatus status;
  std::chrono::steady_clock::time_point heard;
};

/// The table, and a footer per node (one over ZeroMQ; over NATS each node heard from in the last
/// 5 s: one that stopped or died drops out).
void print_table(const std::map<std::string, Row>& rows, bool tty,
                 const std::map<std::string, HeardStatus>& nodes) {
  if (tty) std::printf("\033[H\033[2J");
  std::printf("%-20s %-12s %5s %-12s %9s %9s %6s %10s %8s\n", "stream", "label", "conf",
              "runner-up", "q1", "qc", "fill", "latency", "updates");
  for (const auto& [id, r] : rows) {
    std::string label = r.ended           ? "(ended: " + r.end_reason + ")"
                        : r.label.empty() ? "..."
                                          : r.label;
    std::printf("%-20s %-12s %4.0f%% %-12s %9.3f %9.3f %5.0f%% %8.0fus %8llu\n", id.c_str(),
                label.c_str(), 100 * r.confidence, r.runner_up.c_str(), r.q1, r.qc, 100 * r.fill,
                r.latency_us, (unsigned long long)r.updates);
  }
  const auto now = std::chrono::steady_clock::now();
  for (const auto& [name, n] : nodes)
    if (now - n.heard <= std::chrono::seconds(5)) print_status(n.status);
  if (!tty) std::printf("\n");
  std::fflush(stdout);
}

void print_status(const wire::NodeStatus& st) {
  std::printf("node%s%s: %u streams, %llu frames in, %llu updates out",
              st.node().empty() ? "" : " ", st.node().c_str(), st.active_streams(),
              (unsigned long long)st.frames_in(), (unsigned long long)st.updates_out());
  if (!st.node().empty()) {  // (over NATS)
    std::string parts;
    for (auto p : st.partitions()) {
      if (!parts.empty()) parts += ',';
      parts += std::to_string(p);
    }
    std::printf(", partitions [%s]", parts.c_str());
    if (st.fenced()) std::printf(", %llu fenced", (unsigned long long)st.fenced());
  }
  // the node's own receive -> publish latency over its last second (none if nothing was sent)
  if (st.latency_max_us() > 0)
    std::printf(", node latency p50 %.0f us p99 %.0f us", st.latency_p50_us(), st.latency_p99_us());
  if (st.has_colocated_cpu())  // (light load: the receiving and I/O threads on one CPU)
    std::printf(", on CPU %u", st.colocated_cpu());
  std::printf("\n");
  if (st.has_recording()) {  // the node's --record
    const auto& r = st.recording();
    std::printf("recording %s: %llu records, %llu bytes%s", r.path().c_str(),
                (unsigned long long)r.records(), (unsigned long long)r.bytes(),
                r.failing() ? ", FAILING: " : "");
    if (r.failing()) std::printf("%s", r.error().c_str());
    if (r.lost_records())
      std::printf("; not recorded: %llu messages, %llu bytes", (unsigned long long)r.lost_records(),
                  (unsigned long long)r.lost_bytes());
    std::printf("\n");
  }
}

// One update: a JSON line, or into its stream's row of the table.
void show_update(const wire::FeatureUpdate& u, bool json, std::map<std::string, Row>& rows) {
  const double lat =
      u.receive_time_ns() ? (double(stream::now_ns()) - double(u.receive_time_ns())) / 1000.0 : 0.0;
  if (json) {
    nlohmann::json j = room::update_json(u);
    j["latency_us"] = lat;
    std::printf("%s\n", j.dump().c_str());
    std::fflush(stdout);
    return;
  }
  Row& r = rows[u.stream_id()];
  r.ended = u.ended();
  r.end_reason = u.end_reason();
  if (u.ended()) return;
  r.label = u.label();
  r.confidence = u.confidence();
  r.runner_up = u.runner_up();
  r.q1 = u.q1();
  r.qc = u.qc();
  r.fill = u.window_fill();
  r.latency_us = lat;
  r.seq = u.sequence();
  ++r.updates;
}
}  // namespace

namespace {

/// What the user asked for.
struct SubscribeOptions {
  std::string prefix, endpoint, where;
  bool json = false;
  long long count = -1;
  double duration = -1;
  stream::CurveClient curve;
  NatsOptions nats;
};

SubscribeOptions parse_subscribe(cli::Args& args) {
  SubscribeOptions o;
  o.prefix = args.value_or("stream", "");
  o.json = args.flag("json");
  o.count = args.integer_or("count", -1);
  o.duration = args.number_or("duration", -1);
  o.curve = parse_curve_client(args);
  o.nats = parse_nats_options(args);
  auto pos = args.positionals();
  if (pos.size() > 1) throw cli::UsageError("expected at most one ENDPOINT");
  o.endpoint = pos.empty() ? "tcp://127.0.0.1:45455" : pos[0];
  if (!o.nats.urls.empty() && (!pos.empty() || o.curve.enabled()))
    throw cli::UsageError("--nats reads from a NATS server: no ENDPOINT or CURVE keys with it");
  o.where = !o.nats.urls.empty() ? "nats " + stream::nats::redacted(o.nats.urls) : o.endpoint;
  return o;
}

/// ZeroMQ connects in the background and says nothing when no node is there: said after 2 s.
void say_nothing_came(const SubscribeOptions& o) {
  std::fprintf(stderr,
               "kinespec subscribe: nothing from %s for 2 s: is a node publishing there "
               "(kinespec node --%s %s) and is anything streaming to it?%s\n",
               o.where.c_str(), !o.nats.urls.empty() ? "nats" : "pub",
               !o.nats.urls.empty() ? stream::nats::redacted(o.nats.urls).c_str()
                                    : o.endpoint.c_str(),
               o.curve.enabled() ? " (with CURVE: is this client's key on the node's "
                                   "--curve-allow list, and the server key the node's?)"
                                 : "");
}

}  // namespace

int cmd_subscribe(cli::Args& args) {
  const SubscribeOptions o = parse_subscribe(args);
  install_stop_handlers();
  // One of two sources: a node's ZeroMQ PUB, or every node's updates on a NATS server.
  stream::UpdateSourceOptions so;
  so.endpoint = o.endpoint;
  so.curve = o.curve;
  so.stream_prefix = o.prefix;
  so.nats_url = o.nats.urls;
  so.nats_credentials = o.nats.credentials;
  so.client_name = "kinespec subscribe";
  stream::UpdateSource source(so);
  const bool tty = !o.json && ::isatty(STDOUT_FILENO);
  std::map<std::string, Row> rows;
  wire::FeatureUpdate u;
  wire::NodeStatus status;
  std::map<std::string, HeardStatus> nodes;  // the last status of each (by its name)
  long long seen = 0;
  const auto start = std::chrono::steady_clock::now();
  auto next_draw = start, last_heard = start;
  bool warned = false, heard = false;
  // the next messages, waiting up to `wait` for the first of a batch; whether any came
  auto read_batch = [&](std::chrono::milliseconds wait) {
    bool any = false;
    std::string_view t, body;
    for (bool first = true; source.next(first, wait, t, body); first = false) {
      any = true;
      last_heard = std::chrono::steady_clock::now();
      warned = false;
      if (!heard)  // (scripts wait for this line instead of guessing how long connecting takes)
        std::fprintf(stderr, "kinespec subscribe: receiving from %s\n", o.where.c_str());
      heard = true;
      if (t == "status") {
        if (status.ParseFromArray(body.data(), int(body.size())))
          nodes[status.node()] = {status, last_heard};
        continue;
      }
      if (t.substr(2, o.prefix.size()) != o.prefix) continue;  // (NATS: every stream comes)
      if (!u.ParseFromArray(body.data(), int(body.size()))) continue;
      ++seen;
      show_update(u, o.json, rows);
      if (o.count >= 0 && seen >= o.count) break;
    }
    return any;
  };
  while (!stop_requested().load()) {
    const auto now = std::chrono::steady_clock::now();
    if (!warned && now - last_heard > std::chrono::seconds(2)) {
      say_nothing_came(o);
      warned = true;
    }
    if (o.duration >= 0 && now - start >= std::chrono::duration<double>(o.duration)) break;
    if (o.count >= 0 && seen >= o.count) break;
    if (!o.json && now >= next_draw) {
      print_table(rows, tty, nodes);
      next_draw = now + std::chrono::milliseconds(tty ? 500 : 1000);
    }
    read_batch(std::chrono::milliseconds(50));
  }
  // stopped (SIGINT): what has already arrived is shown first (stream::kDrainMax)
  const auto drain_end = std::chrono::steady_clock::now() + stream::kDrainMax;
  while (stop_requested().load() && !(o.count >= 0 && seen >= o.count) &&
         std::chrono::steady_clock::now() < drain_end && read_batch(stream::kDrainQuiet)) {
  }
  if (!o.json) print_table(rows, false, nodes);
  return heard ? 0 : 1;  // nothing ever arrived: the endpoint is wrong or the node is not there
}

}  // namespace kinespec::tools
