#include <cstdio>
#include <filesystem>
#include <iostream>
#include <thread>

#include "commands.hpp"
#include "live_options.hpp"
#include "nats_options.hpp"
#include "resources.hpp"
#include "room/dashboard.hpp"
#include "room/teach_gate.hpp"
#include "signals.hpp"

namespace kinespec::tools {

const std::string kDashboardUsage =
    std::string(
        R"(usage: kinespec dashboard [--node ENDPOINT | --nats URL] [--http HOST:PORT | --no-http]
                          [--allow-origin ORIGIN]... [--max-clients N]
                          [--osc HOST:PORT]... [--osc-hz R] [--model FILE] [--assets DIR]
                          [--control ENDPOINT [--teach-token-file FILE] [--remote-teach]]
                          [--curve-server FILE --curve-key FILE]

The rehearsal room's view of a running node: subscribes to it like any client and
  - serves a live dashboard to browsers (--http, default 127.0.0.1:8080; open http://HOST:PORT/):
    every performer's label (smoothed) with its confidence and runner-up, its labels over the
    last 5 minutes as coloured bands, window fill, q1 and qc over the last 60 s, the (q1, qc)
    plane with the model's category centroids and each performer's trail, the node's status (rates, drops by reason, latency); ended streams are
    greyed. The page needs no build step, redraws 10 times a second whatever the update rate,
    and reconnects by itself when the node or the dashboard restarts;
  - sends OSC to creative tools (--osc, repeatable), per update one bundle (within 2 ms):
      /kinespec/<stream>/features  f q1  f qc  f window_fill
      /kinespec/<stream>/label     s label  f confidence  s runner_up
      /kinespec/<stream>/ended     s reason        (when the stream closes)
    thinned to --osc-hz bundles per second and stream on average (default 30; 0 = every
    update).

Both live here, not in the node, because a subscriber costs the node nothing more than one
more subscriber, and the node keeps doing one thing.

  --node ENDPOINT   the node's PUB (default tcp://127.0.0.1:45455)
  --nats URL        or every node's updates and status on a NATS server (nats://HOST:PORT,
                    or several comma-separated; docs/nats.md)
  --http HOST:PORT  where to serve the page (port 0 picks one; printed at start). The live
                    data go only to pages of the dashboard's own origin (http://HOST:PORT,
                    and localhost for a loopback one) or of --allow-origin, asking by its
                    own address (Host): another site open in the same browser cannot read them
  --allow-origin O  also let pages of origin O (scheme://host[:port]) read them (repeatable)
  --max-clients N   browsers at once (default 64; more are answered 503)
  --no-http         OSC only
  --model FILE      the model whose category centroids the plane shows (default: the shipped;
                    with --control, the node's own model, whatever it switches to)
  --control ENDPOINT  the node's --control endpoint: the page then teaches the room's own
                    movements (a node run with --teach DIR): per performer "example of
                    [label]" start / stop (button, or the performer's number key), undo,
                    "train" (the node switches to the new model at once) and roll back.
                    Only a page opened at the teaching address may (printed at start:
                    http://HOST:PORT/#teach=TOKEN, a new random token each start); every
                    other page only watches, and pages on other machines only watch too
  --teach-token-file FILE  the token from FILE instead (mode 600; kinespec keygen
                    --teach-token FILE): a teaching address that outlives restarts
  --remote-teach    pages on other machines that hold the token may teach as well (with
                    --http on a network address; anyone on the path can read the token:
                    a trusted network only)
  --assets DIR      the page's files (default: )") +
    dashboard_dir() + R"()
  --duration S      stop by itself after S seconds
)" + kNatsCredentialsHelp + kCurveClientHelp;

int cmd_dashboard(cli::Args& args) {
  args.load_config();
  room::DashboardConfig cfg;
  const auto node = args.value("node");
  if (node) cfg.node = *node;
  const NatsOptions nats = parse_nats_options(args);
  cfg.nats = nats.urls;
  cfg.nats_credentials = nats.credentials;
  cfg.http = args.value_or("http", cfg.http);
  if (args.flag("no-http")) cfg.http.clear();
  cfg.osc = args.values("osc");
  cfg.allow_origins = args.values("allow-origin");
  cfg.max_clients = std::size_t(args.number_or("max-clients", double(cfg.max_clients)));
  if (cfg.max_clients < 1) throw cli::UsageError("--max-clients must be at least 1");
  cfg.osc_hz = args.number_or("osc-hz", cfg.osc_hz);
  cfg.model = args.value_or("model", default_model_path());
  cfg.assets = args.value_or("assets", dashboard_dir());
  cfg.control = args.value_or("control", "");
  if (const auto f = args.value("teach-token-file")) cfg.teach_token = room::TeachGate::load_token(*f);
  cfg.remote_teach = args.flag("remote-teach");
  const double duration = args.number_or("duration", -1);
  cfg.curve = parse_curve_client(args);
  args.finish();
  if (!cfg.nats.empty() && (node || cfg.curve.enabled()))
    throw cli::UsageError("--nats follows every node on a NATS server: no --node or CURVE keys");
  if (cfg.control.empty() && (!cfg.teach_token.empty() || cfg.remote_teach))
    throw cli::UsageError("--teach-token-file and --remote-teach are for --control");
  if (cfg.http.empty() && cfg.osc.empty())
    throw cli::UsageError("--no-http and no --osc: nothing to do");
  room::Dashboard d(cfg);
  install_stop_handlers();
  if (!d.http_endpoint().empty()) std::printf("dashboard http://%s/\n", d.http_endpoint().c_str());
  if (!d.teach_url().empty()) std::printf("teach %s\n", d.teach_url().c_str());
  for (const auto& o : cfg.osc) std::printf("osc %s\n", o.c_str());
  std::fflush(stdout);
  std::fprintf(stderr, "kinespec dashboard: following %s\n", d.following().c_str());
  std::jthread timer = stop_after(duration);
  d.run(stop_requested());
  if (timer.joinable()) timer.join();
  const auto& c = d.counters();
  std::fprintf(stderr,
               "kinespec dashboard: stopped; %llu updates, %llu OSC bundles sent (%llu errors); "
               "refused: %llu pages of other origins, %llu over the limit, %llu teaching tokens, "
               "%llu teaching commands of watching pages\n",
               (unsigned long long)c.updates.load(), (unsigned long long)c.osc_sent.load(),
               (unsigned long long)c.osc_errors.load(), (unsigned long long)c.refused_origin.load(),
               (unsigned long long)c.refused_full.load(), (unsigned long long)c.refused_token.load(),
               (unsigned long long)c.refused_teach.load());
  return 0;
}

}  // namespace kinespec::tools
