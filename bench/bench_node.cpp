// The node's work per message, without sockets on the ingest side: Node::ingest() of frames of
// N performers (frames of modern/05_04.bvh, 38 joints + root orientation, as the load tool
// sends them), of repeated descriptions, and the protobuf parse alone. Updates go to the node's
// PUB socket with no subscriber connected (ZeroMQ discards them at once), so the cost of TCP
// sends is not in these figures; bench/load_node measures the whole path.
//   build/bench/bench_node [--benchmark_filter=...]   (KINESPEC_CMU_DIR overrides the folder)
#include <benchmark/benchmark.h>
#include <sys/stat.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <string>
#include <vector>

#include "mocap/feature_input.hpp"
#include "stream/datagram_keys.hpp"
#include "stream/log.hpp"
#include "node/node.hpp"
#include "stream/replay.hpp"
#include "stream/wire.hpp"

namespace ks = kinespec::stream;
namespace kl = kinespec::learn;
namespace kn = kinespec::node;
namespace km = kinespec::mocap;
namespace wire = kinespec::wire;

namespace {

struct Fixture {
  km::LoadedClip clip;
  std::vector<std::vector<float>> pos;
  std::vector<std::array<float, 4>> quat;

  Fixture() {
    const char* env = std::getenv("KINESPEC_CMU_DIR");
    clip = km::load_clip(std::string(env ? env : KINESPEC_DEFAULT_CMU_DIR) + "/modern/05_04.bvh");
    pos.resize(clip.clip.frames);
    quat.resize(clip.clip.frames);
    km::Pose pose;
    for (std::size_t f = 0; f < clip.clip.frames; ++f)
      km::world_frame(clip, f, pose, pos[f], quat[f]);
  }
  std::string description(int p) const {
    ks::StreamInfo info = ks::describe_clip(clip, std::string(1, 'p').append(std::to_string(p)),
                                            std::uint32_t(p + 1));
    info.rate_hz = 120;
    wire::Envelope e;
    ks::to_wire(info, e.mutable_description());
    return e.SerializeAsString();
  }
  void frame(int p, std::uint64_t seq, std::string& out) const {
    ks::FrameData f;
    f.stream_id = std::string(1, 'p').append(std::to_string(p));
    f.session = std::uint32_t(p + 1);
    f.sequence = seq;
    f.capture_time_ns = ks::now_ns();
    const std::size_t k = (seq + std::size_t(p) * 7) % pos.size();
    f.positions = pos[k];
    f.root_orientation = quat[k];
    wire::Envelope e;
    ks::to_wire(f, e.mutable_frame());
    e.SerializeToString(&out);
  }
};

const Fixture& fixture() {
  ks::log_level() = ks::LogLevel::warn;  // no line per stream
  static const Fixture f;
  return f;
}

kn::NodeConfig bench_config() {
  kn::NodeConfig c;
  c.pub = "tcp://127.0.0.1:0";
  c.max_streams = 100000;
  c.threads = std::getenv("BENCH_THREADS") ? std::atoi(std::getenv("BENCH_THREADS")) : 2;
  return c;
}

// One iteration = one frame period: a frame of each of N performers (hop 1: an update each).
// `control`: a node with --control, whose streams compute every part of the embedding (any
// model may be loaded), not only the default model's.
void node_frame_period(benchmark::State& state, bool control) {
  const Fixture& fx = fixture();
  const int n = int(state.range(0));
  kn::NodeConfig config = bench_config();
  if (control) config.control = "tcp://127.0.0.1:0";
  kn::Node node(config, kl::Model::load(KINESPEC_DEFAULT_MODEL));
  for (int p = 0; p < n; ++p) node.ingest(fx.description(p), ks::now_ns());
  std::vector<std::string> frames(static_cast<std::size_t>(n));
  std::uint64_t seq = 0;
  double total_s = 0;
  for (auto _ : state) {
    for (int p = 0; p < n; ++p) fx.frame(p, seq, frames[std::size_t(p)]);
    ++seq;
    const auto t0 = std::chrono::steady_clock::now();
    for (const auto& f : frames) node.ingest(f, ks::now_ns());
    node.flush_pending();
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    state.SetIterationTime(s);
    total_s += s;
  }
  state.counters["us_per_frame"] = 1e6 * total_s / (double(state.iterations()) * n);
}
void BM_NodeFramePeriod(benchmark::State& state) { node_frame_period(state, false); }
void BM_NodeFramePeriodAllParts(benchmark::State& state) { node_frame_period(state, true); }
BENCHMARK(BM_NodeFramePeriod)->Arg(1)->Arg(500)->UseManualTime()->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_NodeFramePeriodAllParts)->Arg(500)->UseManualTime()->Unit(benchmark::kMicrosecond);

// The first frame periods of N streams that start together: the windows fill (and their memory
// is touched for the first time). Reports the slowest of the first 240 periods (2 s).
void BM_NodeStartPeriods(benchmark::State& state) {
  const Fixture& fx = fixture();
  const int n = int(state.range(0));
  std::vector<std::string> frames(static_cast<std::size_t>(n));
  double worst_first = 0, worst = 0, sum = 0;
  int periods = 0;
  for (auto _ : state) {
    kn::Node node(bench_config(), kl::Model::load(KINESPEC_DEFAULT_MODEL));
    for (int p = 0; p < n; ++p) node.ingest(fx.description(p), ks::now_ns());
    for (std::uint64_t seq = 0; seq < 240; ++seq) {
      for (int p = 0; p < n; ++p) fx.frame(p, seq, frames[std::size_t(p)]);
      const auto t0 = std::chrono::steady_clock::now();
      for (const auto& f : frames) node.ingest(f, ks::now_ns());
      node.flush_pending();
      const double s =
          std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count();
      if (seq < 10) worst_first = std::max(worst_first, s);
      worst = std::max(worst, s);
      sum += s;
      ++periods;
    }
  }
  state.counters["first10_worst_us"] = worst_first;
  state.counters["worst_us"] = worst;
  state.counters["mean_us"] = sum / periods;
}
BENCHMARK(BM_NodeStartPeriods)->Arg(500)->Iterations(3)->Unit(benchmark::kMillisecond);

// A stream's first description: validation, skeleton profile, pipeline (filter design, window);
// 2000 streams, all open at the end.
void BM_NodeNewStream(benchmark::State& state) {
  const Fixture& fx = fixture();
  kn::NodeConfig c = bench_config();
  c.threads = 1;
  kn::Node node(c, kl::Model::load(KINESPEC_DEFAULT_MODEL));
  std::vector<std::string> d;
  for (int p = 0; p < 2000; ++p) d.push_back(fx.description(p));
  node.ingest(fx.description(5000), ks::now_ns());  // the first stream plans the FFT
  std::size_t i = 0;
  for (auto _ : state) node.ingest(d[i++], ks::now_ns());
}
BENCHMARK(BM_NodeNewStream)->Iterations(2000)->Unit(benchmark::kMicrosecond);

// A sender repeats its description every second: the repeat must be cheap.
void BM_NodeRepeatedDescription(benchmark::State& state) {
  const Fixture& fx = fixture();
  kn::Node node(bench_config(), kl::Model::load(KINESPEC_DEFAULT_MODEL));
  const std::string d = fx.description(0);
  node.ingest(d, ks::now_ns());
  for (auto _ : state) node.ingest(d, ks::now_ns());
  state.counters["bytes"] = double(d.size());
}
BENCHMARK(BM_NodeRepeatedDescription);

void BM_ParseFrameEnvelope(benchmark::State& state) {
  std::string bytes;
  fixture().frame(0, 1, bytes);
  wire::Envelope env;
  for (auto _ : state) benchmark::DoNotOptimize(ks::parse_envelope(bytes, env));
  state.counters["bytes"] = double(bytes.size());
}
BENCHMARK(BM_ParseFrameEnvelope);

// node --udp-key: what checking one frame's signature costs (the receiving thread does it before
// routing), with 1 and 8 keys in the node's file.
void BM_CheckDatagramSignature(benchmark::State& state) {
  const std::string base = "/tmp/kinespec_bench_" + std::to_string(::getpid());
  std::string last_line;
  {
    std::FILE* f = std::fopen((base + ".keys").c_str(), "w");
    for (int k = 0; k < state.range(0); ++k) {
      last_line = ks::DatagramKeys::generate_line(std::string(1, 'k').append(std::to_string(k)));
      std::fputs(last_line.c_str(), f);
    }
    std::fclose(f);
    f = std::fopen((base + ".key").c_str(), "w");  // the sender's: the last key only
    std::fputs(last_line.c_str(), f);
    std::fclose(f);
    ::chmod((base + ".keys").c_str(), 0600);  // (secrets others can read are refused)
    ::chmod((base + ".key").c_str(), 0600);
  }
  const auto keys = ks::DatagramKeys::load(base + ".keys");
  auto sender = ks::DatagramKeys::load(base + ".key");
  std::remove((base + ".keys").c_str());
  std::remove((base + ".key").c_str());
  std::string bytes;
  fixture().frame(0, 1, bytes);
  const std::size_t envelope = bytes.size();
  sender.sign(bytes);
  if (!keys.open(bytes)) state.SkipWithError("signature not accepted");
  for (auto _ : state) benchmark::DoNotOptimize(keys.open(bytes));
  state.counters["bytes"] = double(envelope);
}
BENCHMARK(BM_CheckDatagramSignature)->Arg(1)->Arg(8);

// The node's anti-replay window per signed datagram: state.range(0) senders of one key, their
// datagrams interleaved in order (what a loaded node takes), each counter once.
void BM_ReplayWindow(benchmark::State& state) {
  const auto senders = std::uint64_t(state.range(0));
  const std::uint64_t now = ks::now_ns();
  ks::ReplayWindow w(now);
  std::uint64_t n = 0;
  for (auto _ : state) {
    const ks::DatagramKeys::Signed s{{}, 0, 1 + n % senders, n / senders, now};
    if (!w.take(s, now)) state.SkipWithError("refused");
    ++n;
  }
}
BENCHMARK(BM_ReplayWindow)->Arg(1)->Arg(500);

}  // namespace

BENCHMARK_MAIN();
