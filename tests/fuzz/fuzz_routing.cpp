// libFuzzer target: a sequence of datagrams -> the node's routing -> its shards, as the node's
// receiving thread does it (peek_stream_id, shard_of_stream, Shard::ingest), with three shards
// and three senders. Checked after every message: every open stream lives in the shard its id
// routes to (one shard per stream), no more streams than --max-streams, the shared stream count
// equals the streams open, and no message is counted twice (frames in + drops <= messages).
//
// Input: records of [flags: u8][length: u16 LE][bytes]; flags & 3 picks the sender (1..3),
// flags >> 2 advances the receive clock by that many milliseconds.
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <string_view>

#include "check.hpp"
#include "stream/log.hpp"
#include "learn/model.hpp"
#include "node/shard.hpp"
#include "stream/wire.hpp"

namespace ks = kinespec::stream;
namespace kl = kinespec::learn;
namespace kn = kinespec::node;

namespace {

constexpr std::size_t kShards = 3;

struct World {
  kl::Model model;
  kn::ModelSlot models{nullptr};
  kn::ShardContext context;
  // shared by every input, as a thread's cache is shared by its streams (bounded; FFT plans are
  // what costs to make)
  kl::AnalyzerCache cache{context.pipeline.weights};
  World() : model(kl::Model::load(KINESPEC_DEFAULT_MODEL)) {
    context.max_streams = 16;
    context.shards = kShards;  // (each takes only the streams routed to it)
    // a short window: the routing is the subject here (a 2 s window at the 10000 Hz a
    // description may claim makes each new stream allocate a 32768-point FFT)
    context.pipeline.window_s = 0.25;
    models.put(std::make_shared<const kl::Model>(model));
    context.models = &models;
    context.parts = model.needed_parts();
    ks::log_level() = ks::LogLevel::error;
    ks::route_protobuf_log();  // as the node does
  }
};

World& world() {
  static World w;
  return w;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  World& w = world();
  kn::ShardShared shared;
  std::unique_ptr<kn::Shard> shards[kShards];
  for (std::size_t i = 0; i < kShards; ++i)
    shards[i] = std::make_unique<kn::Shard>(w.context, shared, i);
  kl::AnalyzerCache& cache = w.cache;
  std::vector<kn::Outgoing> out;
  std::size_t out_count = 0;
  std::uint64_t t = 1'700'000'000'000'000'000ull, messages = 0;
  std::size_t pos = 0;
  while (pos + 3 <= size) {
    const std::uint8_t flags = data[pos];
    std::size_t len = data[pos + 1] | (std::size_t(data[pos + 2]) << 8);
    pos += 3;
    if (len > size - pos) len = size - pos;
    const std::string_view msg(reinterpret_cast<const char*>(data + pos), len);
    pos += len;
    t += std::uint64_t(flags >> 2) * 1'000'000ull;
    const std::size_t s = kn::shard_of_stream(ks::peek_stream_id(msg), kShards);
    shards[s]->ingest(msg, t, cache, 1 + (flags & 3));
    ++messages;
    shards[s]->take_out(out, out_count);
    out_count = 0;

    std::uint64_t counted = 0;
    std::size_t open = 0;
    for (std::size_t k = 0; k < kShards; ++k) {
      const auto& c = shards[k]->counters();
      counted += c.frames_in;
      for (const auto d : c.drops) counted += d;
      for (const auto& id : shards[k]->stream_ids()) {
        check(kn::shard_of_stream(id, kShards) == k,
              "a stream in a shard its id does not route to");
        ++open;
      }
    }
    check(counted <= messages, "a message counted twice");
    check(open <= w.context.max_streams, "more streams than --max-streams");
    check(open == shared.active_streams.load(),
          "shared stream count differs from the streams open");
    check(cache.size() <= cache.capacity(), "analyzer cache beyond its capacity");
  }
  for (auto& s : shards) s->end_all("fuzz");
  return 0;
}
