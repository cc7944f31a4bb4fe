#include <chrono>
#include <cstdio>
#include <iostream>
#include <limits>

#include "commands.hpp"
#include "nats_options.hpp"
#include "signals.hpp"
#include "stream/nats.hpp"
#include "stream/recording.hpp"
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

int cmd_record(cli::Args& args) {
  const auto udps = args.values("udp");
  const auto pulls = args.values("zmq");
  const auto subs = args.values("zmq-sub");
  const NatsOptions nats_options = parse_nats_options(args);
  const std::optional<std::string> nats_url =
      nats_options.urls.empty() ? std::nullopt : std::optional<std::string>(nats_options.urls);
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
  const auto key_file = args.value("udp-key");
  args.finish();
  if (key_file && udps.empty()) throw cli::UsageError("--udp-key checks UDP datagrams: give --udp");
  stream::DatagramKeys keys;
  if (key_file) keys = stream::DatagramKeys::load(*key_file);
  stream::ReplayWindow window(stream::now_ns());  // signed datagrams: once each, fresh
  if (udps.empty() && pulls.empty() && subs.empty() && !nats_url)
    throw cli::UsageError("give --udp, --zmq, --zmq-sub or --nats");

  install_stop_handlers();
  std::vector<std::unique_ptr<stream::UdpReceiver>> udp;
  for (const auto& u : udps) udp.push_back(std::make_unique<stream::UdpReceiver>(u));
  zmq::context_t ctx(1);
  std::vector<std::unique_ptr<zmq::socket_t>> zs;
  std::vector<std::string> where;
  for (const auto& u : udp) where.push_back(u->describe());
  for (const auto& p : pulls) {
    zs.push_back(std::make_unique<zmq::socket_t>(ctx, zmq::socket_type::pull));
    zs.back()->set(zmq::sockopt::rcvhwm, 1000000);
    where.push_back("zmq pull " + stream::bind_socket(*zs.back(), p));
  }
  for (const auto& s : subs) {
    zs.push_back(std::make_unique<zmq::socket_t>(ctx, zmq::socket_type::sub));
    zs.back()->set(zmq::sockopt::subscribe, "");
    zs.back()->set(zmq::sockopt::rcvhwm, 1000000);
    stream::connect_socket(*zs.back(), s);
    where.push_back("zmq sub " + s);
  }
  // NATS: every partition's frames, on a connection this loop drives (as a node's)
  std::unique_ptr<stream::nats::Connection> nats;
  std::unique_ptr<stream::nats::FrameInput> nats_in;
  if (nats_url) {
    nats = std::make_unique<stream::nats::Connection>(
        *nats_url, "kinespec record", nats_options.credentials, stream::nats::Connection::Driven{});
    nats->set_loop_thread();
    nats_in = std::make_unique<stream::nats::FrameInput>(*nats, unsigned(partitions));
    for (unsigned p = 0; p < unsigned(partitions); ++p)
      nats_in->own(p, std::numeric_limits<std::int64_t>::max());
    where.push_back("nats " + nats->urls());
  }
  auto writer_ptr = std::make_unique<stream::RecordingWriter>(*out);
  std::uint64_t records_before = 0;  // in the files already closed
  int file_no = 0;
  auto rotate = [&] {
    if (max_bytes <= 0 || writer_ptr->bytes() < std::uint64_t(max_bytes)) return;
    writer_ptr->flush();
    writer_ptr->sync();
    records_before += writer_ptr->records();
    writer_ptr = std::make_unique<stream::RecordingWriter>(*out + "." + std::to_string(++file_no));
  };
  if (!quiet) {
    std::string w;
    for (const auto& x : where) w += (w.empty() ? "" : ", ") + x;
    std::fprintf(stderr, "record: recording on %s -> %s\n", w.c_str(), out->c_str());
  }
  std::vector<zmq::socket_t*> zp;
  for (auto& s : zs) zp.push_back(s.get());
  std::vector<int> fds;
  for (auto& u : udp) fds.push_back(u->native_handle());
  const std::size_t nats_item = zp.size() + fds.size();
  if (nats) fds.push_back(-1);  // (its socket: set each round, it changes on a reconnect)
  stream::Poller poller(zp, fds);

  wire::Envelope env;
  std::uint64_t frames = 0, descriptions = 0;
  std::array<std::uint64_t, stream::kDropReasons> drops{};
  auto handle = [&](std::string_view bytes, std::uint64_t t) {
    if (auto why = stream::parse_envelope(bytes, env)) {
      ++drops[std::size_t(*why)];
      return;
    }
    writer_ptr->add(t, bytes);  // the bytes as received (re-serialising dropped unknown fields)
    if (env.has_frame())
      ++frames;
    else
      ++descriptions;
  };
  const auto start = std::chrono::steady_clock::now();
  while (!stop_requested().load()) {
    if (duration >= 0 &&
        std::chrono::steady_clock::now() - start >= std::chrono::duration<double>(duration))
      break;
    if (nats) poller.set_fd(nats_item, nats->fd(), nats->wants_write());
    poller.wait(50);
    if (nats) {
      if (poller.writable(nats_item)) nats->process_write();
      if (poller.readable(nats_item)) nats->process_read();
      nats_in->drain([&](std::string_view b, std::uint64_t t, std::uint64_t) { handle(b, t); });
      nats->process_write();
    }
    // Bounded batches per round, so that under a continuous flood the loop still comes round
    // to the stop check (SIGINT); written with one write() a round.
    for (std::size_t i = 0; i < zp.size(); ++i) {
      if (!poller.readable(i)) continue;
      zmq::message_t m;
      for (int n = 0; n < 4096 && zp[i]->recv(m, zmq::recv_flags::dontwait); ++n)
        handle(std::string_view(static_cast<const char*>(m.data()), m.size()), stream::now_ns());
    }
    for (std::size_t i = 0; i < udp.size(); ++i) {
      if (!poller.readable(zp.size() + i)) continue;
      for (int n = 0; n < 64; ++n) {
        const auto& batch = udp[i]->receive_batch();
        const auto& arrived = udp[i]->batch_times();
        for (std::size_t k = 0; k < batch.size(); ++k) {
          const std::uint64_t t = arrived[k];  // when it came, however long it waited to be read
          const std::string_view d = batch[k];
          if (keys.empty()) {
            handle(d, t);
          } else if (const auto s = keys.open(d)) {
            if (window.take(*s, t))
              handle(s->envelope, t);
            else
              ++drops[std::size_t(stream::DropReason::replayed)];
          } else {
            ++drops[std::size_t(stream::DropReason::unauthenticated)];
          }
        }
        if (batch.size() < 64) break;
      }
    }
    writer_ptr->flush();
    rotate();
  }
  writer_ptr->flush();
  writer_ptr->sync();
  if (!quiet) {
    std::string d;
    for (std::size_t r = 0; r < drops.size(); ++r)
      if (drops[r])
        d += " " + std::string(stream::to_string(stream::DropReason(r))) + "=" +
             std::to_string(drops[r]);
    std::fprintf(stderr, "record: %llu records (%llu frames, %llu descriptions) -> %s%s%s\n",
                 (unsigned long long)(records_before + writer_ptr->records()),
                 (unsigned long long)frames, (unsigned long long)descriptions,
                 (file_no ? *out + " .. " + *out + "." + std::to_string(file_no) : *out).c_str(),
                 d.empty() ? "" : "; not recorded:", d.c_str());
  }
  return 0;
}

}  // namespace kinespec::tools
