#include <chrono>
#include <cstdio>
#include <iostream>
#include <limits>

#include "commands.hpp"
#include "nats_options.hpp"
#include "node/inputs.hpp"
#include "signals.hpp"
#include "stream/nats.hpp"
#include "stream/recording.hpp"
#include "stream/transport.hpp"
#include "stream/transport.hpp"
#include "stream/wire.hpp"

namespace kinespec::tools {

const std::string kRecordUsage =
    std::string(R"(usage: kinespec record (--udp HOST:PORT | --zmq ENDPOINT | --zmq-sub ENDPOINT | --nats URL)... -o FILE
                       [--udp-key FILE] [--max-bytes N] [--duration S] [--quiet]

Writes every description and frame received, with the time it arrived (over UDP the kernel's
stamp, however long it waited to be read), to FILE: an append-only
.kspec file (format 2, proto/README.md): records that each hold a message's bytes exactly as
received and carry a CRC-32C, so a reader can step over a damaged one. What arrives is written
once per receive round (at most 50 ms after it arrived), so SIGINT/SIGTERM, answered within that
round even under a flood, leave a complete recording, and a crash one readable up to its last
whole record. `kinespec replay FILE` plays it back with the recorded timing. Messages that are not kinespec envelopes are counted and not recorded.

  --udp HOST:PORT     receive UDP datagrams on HOST:PORT (bind)
  --zmq ENDPOINT      ZeroMQ PULL bound to ENDPOINT (senders: kinespec replay --zmq)
  --zmq-sub ENDPOINT  ZeroMQ SUB connected to ENDPOINT (a sender's PUB)
  --nats URL          every stream's frames on a NATS server (all its partitions; docs/nats.md)
  --nats-partitions N the server's partitions (default 16, as docs/nats/*.conf)
)") + kNatsCredentialsHelp + R"(  -o, --output FILE   the recording to write (replaced if it exists)
  --udp-key FILE      record only UDP datagrams signed with a key of FILE (as a node's
                      --udp-key); the envelope is recorded, without its signature
  --max-bytes N       start a new file when one reaches N bytes: FILE, then FILE.1, FILE.2, ...
                      (each a complete recording; none is ever deleted)
  --duration S        stop after S seconds (default: until SIGINT/SIGTERM)
  --quiet             no start/summary lines
)";

namespace {

/// What `record` writes: every envelope (the bytes as received), and how many of each kind.
class Take {
 public:
  explicit Take(std::unique_ptr<stream::RecordingWriter> writer) : writer_(std::move(writer)) {}
  void operator()(std::string_view bytes, std::uint64_t t) {
    const auto peek = stream::peek_envelope(bytes);  // (read once, as the node reads it)
    if (!peek.is_envelope()) {
      ++not_envelopes_;
      return;
    }
    writer_->add(t, bytes);  // the bytes as received
    ++(peek.frame ? frames_ : descriptions_);
  }
  /// Writes what the round took; a new file when this one reached `max_bytes` (0: never).
  void end_round(const std::string& out, long long max_bytes) {
    writer_->flush();
    if (max_bytes <= 0 || writer_->bytes() < std::uint64_t(max_bytes)) return;
    writer_->sync();
    records_before_ += writer_->records();
    writer_ = std::make_unique<stream::RecordingWriter>(out + "." + std::to_string(++file_no_));
  }
  void finish() {
    writer_->flush();
    writer_->sync();
  }
  std::string summary(const std::string& out, const node::SignedDatagrams& signed_in) const {
    std::string d;
    const auto add = [&](const char* what, std::uint64_t n) {
      if (n) d.append(" ").append(what).append("=").append(std::to_string(n));
    };
    add("not_an_envelope", not_envelopes_);
    add("unauthenticated", signed_in.unauthenticated());
    add("replayed", signed_in.replayed());
    char b[512];
    std::snprintf(b, sizeof b, "record: %llu records (%llu frames, %llu descriptions) -> %s%s%s",
                  (unsigned long long)(records_before_ + writer_->records()),
                  (unsigned long long)frames_, (unsigned long long)descriptions_,
                  (file_no_ ? out + " .. " + out + "." + std::to_string(file_no_) : out).c_str(),
                  d.empty() ? "" : "; not recorded:", d.c_str());
    return b;
  }

 private:
  std::unique_ptr<stream::RecordingWriter> writer_;
  std::uint64_t records_before_ = 0;  // in the files already closed
  int file_no_ = 0;
  std::uint64_t frames_ = 0, descriptions_ = 0, not_envelopes_ = 0;
};

/// NATS: every partition's frames, on a connection the record loop drives (as a node's).
struct NatsFrames {
  NatsFrames(const NatsOptions& o, unsigned partitions)
      : conn(o.urls, "kinespec record", o.credentials, stream::nats::Connection::Driven{}),
        in(conn, partitions) {
    conn.set_loop_thread();
    for (unsigned p = 0; p < partitions; ++p) in.own(p, std::numeric_limits<std::int64_t>::max());
  }
  stream::nats::Connection conn;
  stream::nats::FrameInput in;
};

}  // namespace

int cmd_record(cli::Args& args) {
  node::InputOptions in;
  in.udp = args.values("udp");
  in.zmq_pull = args.values("zmq");
  in.zmq_sub = args.values("zmq-sub");
  const NatsOptions nats_options = parse_nats_options(args);
  const auto partitions = args.integer_or("nats-partitions", stream::nats::kDefaultPartitions);
  if (partitions < 1 || partitions > 100000)
    throw cli::UsageError("--nats-partitions must be 1..100000");
  args.alias("-o", "output");
  const auto out = args.value("output");
  if (!out) throw cli::UsageError("-o FILE is required");
  const double duration = args.number_or("duration", -1);
  const long long max_bytes = args.integer_or("max-bytes", 0);
  if (max_bytes < 0 || (max_bytes > 0 && max_bytes < 4096))
    throw cli::UsageError("--max-bytes must be at least 4096");
  const bool quiet = args.flag("quiet");
  in.udp_key_file = args.value_or("udp-key", "");
  args.finish();
  if (!in.udp_key_file.empty() && in.udp.empty())
    throw cli::UsageError("--udp-key checks UDP datagrams: give --udp");
  if (in.udp.empty() && in.zmq_pull.empty() && in.zmq_sub.empty() && nats_options.urls.empty())
    throw cli::UsageError("give --udp, --zmq, --zmq-sub or --nats");

  install_stop_handlers();
  zmq::context_t ctx(1);
  Take take(std::make_unique<stream::RecordingWriter>(*out));
  node::InputSet inputs(ctx, in, [&](std::string_view b, std::uint64_t t, std::uint64_t) { take(b, t); });
  std::unique_ptr<NatsFrames> nats;
  if (!nats_options.urls.empty()) {
    nats = std::make_unique<NatsFrames>(nats_options, unsigned(partitions));
    inputs.add(stream::nats::make_frame_input(nats->conn, nats->in));
  }
  if (!quiet) {
    std::string w;
    for (const auto& u : inputs.udp_endpoints()) w += (w.empty() ? "" : ", ") + u;
    for (const auto& p : inputs.pull_endpoints()) w += (w.empty() ? "" : ", ") + ("zmq pull " + p);
    for (const auto& s : in.zmq_sub) w += (w.empty() ? "" : ", ") + ("zmq sub " + s);
    if (nats) w += (w.empty() ? "" : ", ") + ("nats " + nats->conn.urls());
    std::fprintf(stderr, "record: recording on %s -> %s\n", w.c_str(), out->c_str());
  }
  std::vector<zmq::pollitem_t> items;
  for (std::size_t i = 0; i < inputs.size(); ++i) items.push_back(inputs.poll_item(i));
  stream::Poller poller(std::move(items));
  const auto start = std::chrono::steady_clock::now();
  // What arrives is written once a round (bounded batches per input: under a flood the loop
  // still comes round to the stop check), with one write() a round.
  auto round = [&](int wait_ms) {
    for (std::size_t i = 0; i < inputs.size(); ++i) poller.set_item(i, inputs.poll_item(i));
    const bool ready = poller.wait(wait_ms);
    inputs.receive(poller);
    inputs.end_round();  // (NATS: what it wrote, its PONGs)
    take.end_round(*out, max_bytes);
    return ready;
  };
  while (!stop_requested().load()) {
    if (duration >= 0 &&
        std::chrono::steady_clock::now() - start >= std::chrono::duration<double>(duration))
      break;
    round(50);
  }
  // stopped (SIGINT): what has already arrived is recorded first (stream::kDrainMax)
  const auto drain_end = std::chrono::steady_clock::now() + stream::kDrainMax;
  while (stop_requested().load() && std::chrono::steady_clock::now() < drain_end &&
         round(int(stream::kDrainQuiet.count()))) {
  }
  take.finish();
  if (!quiet) std::fprintf(stderr, "%s\n", take.summary(*out, inputs.signed_datagrams()).c_str());
  return 0;
}

}  // namespace kinespec::tools
