#include <cstdio>
#include <filesystem>
#include <optional>
#include <iostream>

#include "clip_arg.hpp"
#include "commands.hpp"
#include "live_options.hpp"
#include "offline_options.hpp"
#include "signals.hpp"
#include "sink_options.hpp"
#include "nats_options.hpp"
#include "stream/nats.hpp"
#include "stream/replay.hpp"

namespace kinespec::tools {

const std::string kReplayUsage =
    std::string(R"(usage: kinespec replay FILE[@RATE]... (--udp HOST:PORT | --zmq ENDPOINT | --zmq-pub ENDPOINT | --nats URL)
                       [--udp-key FILE | --curve-server FILE --curve-key FILE] [--speed X] [--loop] [--rate-hz R] [--id ID]... [--profile FILE] [--quiet]

Streams recorded motion as if live. Each clip (.bvh, or .amc with its .asf beside it) is one
performer; a .kspec recording (from kinespec record) replays every stream in it. All files run
concurrently at their own rates on an absolute schedule (start + n / rate, no drift); clips get
sequence numbers from 0 and capture time = send time, and their description is sent at the start
and every second. Recordings are sent as recorded (same payloads, same relative timing), each
record read from the file as it is sent (a recording of hours replays in a few MB); a damaged
record is skipped with a warning naming its byte range, and everything else is sent (format 1
and 2).
A clip's frame rate is FILE@RATE's, else --rate-hz, else the one a MANIFEST.tsv beside its
category folder lists for it (../shared/cmu: the cgspeed salsa BVH files say 120 Hz and are 60 Hz;
AMC files have no rate), else the file's (AMC: 120 Hz).

  --udp HOST:PORT     send UDP datagrams (e.g. to a node's --udp)
  --zmq ENDPOINT      ZeroMQ PUSH, connecting to ENDPOINT (a node's --zmq-pull or kinespec record --zmq)
  --zmq-pub ENDPOINT  ZeroMQ PUB, bound to ENDPOINT (a node's --zmq-sub connects to it)
  --nats URL          publish on a NATS server (nats://HOST:PORT[,...]), each stream on
                      kinespec.frames.<sender>.<stream>, for the nodes that hold its
                      partition (<sender>: this sender's name, its NKey's public key)
)") + kNatsCredentialsHelp + R"(  --udp-key FILE      sign every datagram with the first key of FILE (for a node's --udp-key)
  --curve-server FILE --curve-key FILE
                      with --zmq: connect with CURVE to a node run with --curve-key (FILE.pub
                      of the node, this sender's secret key; its .pub on the node's allow-list)
  --speed X           time scale: 2 = twice as fast; 0 = as fast as possible (default 1)
  --loop              start every file again when it ends (until SIGINT/SIGTERM), as a new
                      session: the node starts its window again rather than take the jump
                      from the last frame to the first for movement
  --rate-hz R         frame rate for every clip without @RATE
  --id ID             stream id of the n-th clip (repeat per clip; default: the file name stem)
  --profile FILE      joint mapping file for clips of an unknown skeleton
  --quiet             no status line

Exit status 1 when at least a quarter of the messages were refused (over UDP: nothing listens at
HOST:PORT). ZeroMQ PUSH queues messages until a receiver connects and cannot tell.
)";

namespace {

/// Every file a track: a recording's streams as recorded, a clip one performer (its id the
/// n-th --id, else its file's name).
std::vector<std::unique_ptr<stream::Track>> tracks_of(const std::vector<std::string>& files,
                                                      const std::vector<std::string>& ids,
                                                      const ClipOptions& co, bool loop) {
  std::vector<std::unique_ptr<stream::Track>> tracks;
  std::size_t clip_n = 0;
  for (const auto& f : files) {
    if (std::filesystem::path(f).extension() == ".kspec") {
      auto index = stream::index_recording(f);
      for (const auto& p : index.problems(f))
        std::fprintf(stderr, "kinespec replay: warning: %s\n", p.c_str());
      tracks.push_back(stream::make_recording_track(f, std::move(index), loop));
    } else {
      const ClipArg ca = parse_clip_arg(f);
      const auto lc = mocap::load_clip(ca.path, clip_rate_hz(ca, co.rate_hz), co.profile_file);
      const std::string id =
          clip_n < ids.size() ? ids[clip_n] : std::filesystem::path(ca.path).stem().string();
      ++clip_n;
      tracks.push_back(stream::make_clip_track(lc, id, loop));
    }
  }
  if (ids.size() > clip_n) throw cli::UsageError("more --id than clips");
  return tracks;
}

}  // namespace

int cmd_replay(cli::Args& args) {
  const SinkOptions to = SinkOptions::parse(args, true);
  const double speed = args.number_or("speed", 1.0);
  if (speed < 0) throw cli::UsageError("--speed must be >= 0");
  const bool loop = args.flag("loop");
  const bool quiet = args.flag("quiet");
  const auto ids = args.values("id");
  const ClipOptions co = ClipOptions::parse(args);
  const auto files = args.positionals();
  if (files.empty()) throw cli::UsageError("no file to replay");
  to.check();
  auto tracks = tracks_of(files, ids, co, loop);
  zmq::context_t ctx(1);
  const std::unique_ptr<stream::Sink> sink = to.open(ctx, "kinespec replay");
  const stream::CurveClient& curve = to.curve;
  install_stop_handlers();
  double total = 0;
  for (const auto& t : tracks) total = std::max(total, t->duration_s());
  if (speed > 0) total /= speed;
  auto status = [&](double elapsed) {
    if (quiet) return;
    std::string line = "replay " + std::to_string(int(elapsed)) + "/" +
                       (loop ? std::string("loop") : std::to_string(int(total + 0.5))) + " s";
    for (const auto& t : tracks) {
      line += " | " + std::filesystem::path(t->name()).filename().string() + " " +
              std::to_string(t->frames_sent()) + "/" + std::to_string(t->frames_total());
    }
    std::fprintf(stderr, "%s\n", line.c_str());
  };
  if (!quiet)
    std::fprintf(stderr, "replay: %zu file(s) -> %s\n", tracks.size(), sink->describe().c_str());
  const auto st = stream::run_replay(tracks, *sink, speed, stop_requested(), status);
  if (!quiet) {
    std::fprintf(stderr,
                 "replay: done, %llu messages (%llu frames) sent, %llu refused by the transport, "
                 "worst lateness %.3f ms\n",
                 (unsigned long long)st.sent, (unsigned long long)st.frames,
                 (unsigned long long)st.not_sent, st.max_lateness_ms);
  }
  // Over UDP the kernel refuses sends to a port nothing listens on (every other datagram, as the
  // "port unreachable" answers come back); with a receiver none is refused.
  const std::uint64_t messages = st.sent + st.not_sent;
  if (messages > 0 && st.not_sent * 4 >= messages) {
    std::fprintf(
        stderr,
        "kinespec replay: %llu of %llu messages were refused by %s: nothing is "
        "receiving there (start kinespec node or kinespec record on it first)%s\n",
        (unsigned long long)st.not_sent, (unsigned long long)messages, sink->describe().c_str(),
        curve.enabled() ? ", or the node refused this sender's CURVE key (see its log)" : "");
    return 1;
  }
  return 0;
}

}  // namespace kinespec::tools
