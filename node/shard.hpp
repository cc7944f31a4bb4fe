#pragma once
/// \file shard.hpp
/// A share of a node's streams: per stream its description, sequence state and
/// learn::PerformerPipeline; what arrives for them (Envelope bytes) in, serialised updates out. No
/// sockets and no threads of its own: one thread at a time calls it (its worker, or the node's
/// receiving thread). Streams are assigned to shards by stream id, so a
/// stream's messages are handled in arrival order by one thread.

#include <array>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

#include "counters.hpp"
#include "learn/model.hpp"
#include "learn/performer.hpp"
#include "stream/wire.hpp"

namespace kinespec::node {

/// A message for the PUB socket: topic, serialised body, and for a feature update the receive
/// time of its frame (the node appends the publish time when it hands the update to ZeroMQ).
struct Outgoing {
  std::string topic, body;
  std::uint64_t receive_ns = 0;
  bool is_update = false;  ///< publish_time_ns still to append, latency to count
};

/// The model the shards label with, replaceable while they run: the node's thread put()s a new
/// one, and each shard takes it before the next message it handles (one atomic load a message
/// tells it there is one). A shard keeps the model it uses alive (shared_ptr) until it moves on.
class ModelSlot {
 public:
  explicit ModelSlot(std::shared_ptr<const learn::Model> model) : model_(std::move(model)) {}
  /// Any thread.
  void put(std::shared_ptr<const learn::Model> model) {
    const std::lock_guard lock(mutex_);
    model_ = std::move(model);
    generation_.fetch_add(1, std::memory_order_release);
  }
  [[nodiscard]] std::shared_ptr<const learn::Model> get() const {
    const std::lock_guard lock(mutex_);
    return model_;
  }
  /// Changes with every put().
  [[nodiscard]] std::uint64_t generation() const noexcept {
    return generation_.load(std::memory_order_acquire);
  }

 private:
  mutable std::mutex mutex_;
  std::shared_ptr<const learn::Model> model_;
  std::atomic<std::uint64_t> generation_{0};
};

/// What the shards of a node read: made by the node before its shards, from its configuration
/// and model, and outliving them (the node owns it; only the model in `models` changes while
/// they run).
struct ShardContext {
  learn::PipelineSettings pipeline;
  double stream_timeout_s = 5.0;   ///< a stream silent this long is closed
  std::size_t max_streams = 1024;  ///< more concurrent streams are refused (across shards)
  ModelSlot* models = nullptr;
  /// The embedding parts every stream's pipeline computes: the model's, or all of them where
  /// the model can change (a model that needs another part would need the windows again).
  dsp::PartMask parts;
  double publish_hz = 0;                ///< NodeConfig::publish_hz
  wire::PipelineSettings settings_msg;  ///< `pipeline` as every update carries it
  std::size_t shards = 1;               ///< how many shards share the streams (shard_of_stream)
};

/// What the shards of a node share and change: the stream count (for the cap), and "warned
/// once" flags per drop reason. Owned by the node, like the context.
struct ShardShared {
  std::atomic<std::size_t> active_streams{0};
  std::array<std::atomic<bool>, stream::kDropReasons> warned{};
};

class Shard {
 public:
  /// `index`: which of the context's shards this one is (it takes only the streams routed to it).
  Shard(const ShardContext& context, ShardShared& shared, std::size_t index = 0);
  ~Shard();
  Shard(const Shard&) = delete;
  Shard& operator=(const Shard&) = delete;

  /// One received message (Envelope bytes). `scratch`: the calling thread's analyzers (FFT
  /// buffers), used for whichever stream the message is for.
  /// `source`: the sender (stream::UdpReceiver::batch_sources(); 0 for ZeroMQ). A stream is bound to
  /// the source of its description: messages for it from another source are dropped
  /// (foreign_source) unless its own source has been silent for a second, when a description
  /// from the new one takes the stream over (a sender restarted on another port).
  void ingest(std::string_view bytes, std::uint64_t receive_ns, learn::AnalyzerCache& scratch,
              std::uint64_t source = 0);
  /// Closes the streams silent for longer than the timeout ('ended', reason "timeout").
  void close_idle_streams();
  /// Closes every stream ('ended' with `reason`).
  void end_all(const std::string& reason);

  /// Messages produced, in order: out()[0, out_count()). take_out() hands them over by swapping
  /// strings (their buffers circulate, no allocation in steady state).
  void take_out(std::vector<Outgoing>& to, std::size_t& to_count);
  [[nodiscard]] std::size_t out_count() const noexcept { return out_count_; }
  [[nodiscard]] const NodeCounters& counters() const noexcept { return counters_; }
  /// The ids of the streams open in this shard (for checks: allocates).
  [[nodiscard]] std::vector<std::string> stream_ids() const;

 private:
  struct StreamState;
  using Streams = std::unordered_map<std::string, std::unique_ptr<StreamState>>;
  /// A description of a stream that is open: true when it is done with (a repeat, a rebind,
  /// a forger's refused); false when it is a new session (the old one ended).
  bool known_description(Streams::iterator it, const stream::StreamInfo& info,
                         std::string_view bytes, std::uint64_t source);
  /// A slot under the streams' cap (shared by every shard), or false (refused, counted).
  bool take_slot(const std::string& stream_id);
  /// A stream's state made from its description, or nullptr saying `why`.
  std::unique_ptr<StreamState> new_stream(stream::StreamInfo info, learn::AnalyzerCache& scratch,
                                          std::string& why);
  void on_description(const wire::StreamDescription& d, std::string_view bytes,
                      learn::AnalyzerCache& scratch, std::uint64_t source);
  void on_frame(const wire::SkeletonFrame& f, std::uint64_t receive_ns, learn::AnalyzerCache& scratch,
                std::uint64_t source);
  void publish_update(StreamState& s, const learn::PipelineOutput& out, const wire::SkeletonFrame& f,
                      std::uint64_t receive_ns);
  void publish_ended(StreamState& s, const std::string& reason);
  /// --publish-hz: whether the update of frame `seq`, labelled `label`, is published.
  [[nodiscard]] bool publish_due(StreamState& s, std::uint64_t seq, int label) const noexcept;
  Outgoing& next_out();
  void remember_description(StreamState& s, std::string_view bytes);
  void erase_stream(Streams::iterator it);
  void drop(stream::DropReason r, const std::string& stream_id);

  /// Takes the slot's model if it changed: every stream gets a new learn::Labeller of it (its label
  /// smoothing starts again; its filters and windows go on).
  void follow_model();

  const ShardContext& context_;
  std::size_t index_;
  std::shared_ptr<const learn::Model> model_;  // the slot's, as of model_generation_
  std::uint64_t model_generation_ = 0;
  ShardShared& shared_;
  Streams streams_;
  /// Each stream's description bytes (the key views StreamState::description_bytes) -> stream.
  std::unordered_map<std::string_view, StreamState*> by_description_;
  NodeCounters counters_;
  wire::Envelope env_;
  wire::FeatureUpdate update_;
  std::vector<Outgoing> out_;  // slots reused; out_count_ in use
  std::size_t out_count_ = 0;
};

/// The shard of `shards` that serves the stream `stream_id` (the node routes every message by
/// the id peek_stream_id reads; a shard refuses a message whose parsed id routes elsewhere).
[[nodiscard]] inline std::size_t shard_of_stream(std::string_view stream_id,
                                                 std::size_t shards) noexcept {
  return shards <= 1 ? 0 : std::hash<std::string_view>{}(stream_id) % shards;
}

/// Swaps from[0, from_count) onto the end of to (growing it), and empties from.
void move_outgoing(std::vector<Outgoing>& from, std::size_t& from_count, std::vector<Outgoing>& to,
                   std::size_t& to_count);

}  // namespace kinespec::node
