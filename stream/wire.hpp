#pragma once
/// \file wire.hpp
/// The one boundary between protobuf messages (proto/kinespec.proto) and kinespec's value
/// types, with the validation of everything that arrives from the network or a recording.

#include <array>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "kinespec.pb.h"

namespace kinespec::stream {

/// Largest datagram / message the node accepts (bytes). A frame of 31 joints is ~400 bytes;
/// descriptions of big skeletons can be a few KiB.
inline constexpr std::size_t kMaxMessageBytes = 65000;
/// Largest skeleton a description may declare.
inline constexpr std::size_t kMaxJoints = 512;

/// Why an incoming message was dropped. Counted per reason by the node and the recorder.
enum class DropReason : int {
  not_protobuf,      ///< bytes do not parse as an Envelope
  oversize,          ///< longer than kMaxMessageBytes
  empty_envelope,    ///< parses, but carries neither a description nor a frame
  bad_description,   ///< a description that fails validation (see validate_description)
  bad_stream_id,     ///< stream id empty, too long or with characters outside [A-Za-z0-9_.:-]
  no_description,    ///< a frame whose stream (and session) has no description yet
  joint_count,       ///< positions.size() != 3 * joints of the description
  orientation_size,  ///< a root orientation with other than 4 components (x, y, z, w)
  non_finite,        ///< NaN or Inf in positions or orientation
  absurd_value,   ///< |coordinate| > 1e6 units, or a root orientation that is not a unit quaternion
  duplicate,      ///< a sequence number seen already
  late,           ///< older than the newest frame of the stream (out of order)
  sequence_jump,  ///< further ahead of the stream's newest frame than it can have been silent
  foreign_source,   ///< for a stream bound to another sender (address and port)
  stream_cap,       ///< a new stream beyond --max-streams
  unroutable,       ///< the stream id protobuf parses is not the one read for routing
                    ///< (peek_stream_id gave up, e.g. on deeply nested unknown groups)
  unauthenticated,  ///< a UDP datagram without a valid tag of a known key (node --udp-key)
  replayed,         ///< a signed datagram seen already, or not fresh (stream::ReplayWindow)
  wrong_partition,  ///< a NATS message on a partition that is not its stream's (not mapped there)
  count_            ///< number of reasons
};
inline constexpr std::size_t kDropReasons = static_cast<std::size_t>(DropReason::count_);
[[nodiscard]] const char* to_string(DropReason r) noexcept;

/// A validated stream description (the value type behind wire::StreamDescription).
struct StreamInfo {
  std::string stream_id;
  std::uint32_t session = 0;
  std::vector<std::string> joint_names;
  std::vector<int> parents;
  std::string units;
  wire::UpAxis up_axis = wire::UP_Y;
  double rate_hz = 0;
  std::string source;
  double body_height = 0;
  std::string skeleton_profile;
  std::vector<int> profile_joints;  ///< empty, or a joint index per profile role (20)
  bool operator==(const StreamInfo&) const = default;
  /// The coordinate index of up_axis: 0 x, 1 y, 2 z (PerformerPipeline's up_axis).
  [[nodiscard]] int up_axis_index() const noexcept {
    return up_axis == wire::UP_X ? 0 : up_axis == wire::UP_Z ? 2 : 1;
  }
};

[[nodiscard]] bool valid_stream_id(std::string_view id) noexcept;

/// Checks and converts a description: stream id, 1..kMaxJoints joints with unique names,
/// parents in -1..i-1 (parents precede children, so no cycles), rate in (0, 10000], body height
/// finite and > 0, profile_joints empty or 20 joint indices. On failure returns std::nullopt and
/// sets `why`.
[[nodiscard]] std::optional<StreamInfo> from_wire(const wire::StreamDescription& d,
                                                  std::string* why = nullptr);
void to_wire(const StreamInfo& info, wire::StreamDescription* out);

/// A frame as a value (for the replay and recorder tools; the node reads the protobuf
/// message in place).
struct FrameData {
  std::string stream_id;
  std::uint32_t session = 0;
  std::uint64_t sequence = 0;
  std::uint64_t capture_time_ns = 0;
  std::vector<float> positions;
  std::optional<std::array<float, 4>> root_orientation;  ///< w, x, y, z
};
void to_wire(const FrameData& f, wire::SkeletonFrame* out);

/// Checks a frame against its stream's description: joint count, finite values, absurd values,
/// orientation a unit quaternion (|q| within 1e-3 of 1) if present. Returns the drop reason or
/// std::nullopt if the frame is good.
[[nodiscard]] std::optional<DropReason> validate_frame(const wire::SkeletonFrame& f,
                                                       std::size_t joints) noexcept;

/// Parses bytes into `env` (reused: no allocation once warmed up for same-size messages).
/// Returns the drop reason on failure.
[[nodiscard]] std::optional<DropReason> parse_envelope(std::string_view bytes,
                                                       wire::Envelope& env) noexcept;

/// What an Envelope's bytes hold, read without parsing the whole message: its stream id (field
/// 1 of its description or frame), whether it is a description or a frame, with protobuf's
/// rules for repeated fields (the last oneof case wins, occurrences of one case merge, the last
/// stream_id wins), and whether the bytes are protobuf's wire format at all (well_formed). The
/// node reads each message so once: it routes it to its shard by the id, records it if it is
/// an envelope, offers it to teaching; the shard then parses it, once.
struct EnvelopePeek {
  std::string_view stream_id;  ///< a view into the bytes; empty if none
  bool description = false, frame = false;
  bool well_formed = false;
  /// A description or a frame, in the wire format: what a recording keeps.
  [[nodiscard]] bool is_envelope() const noexcept { return well_formed && (description || frame); }
};
[[nodiscard]] EnvelopePeek peek_envelope(std::string_view bytes) noexcept;

/// peek_envelope(bytes).stream_id: empty if there is none or the bytes are not protobuf.
[[nodiscard]] inline std::string_view peek_stream_id(std::string_view bytes) noexcept {
  return peek_envelope(bytes).stream_id;
}

/// Whether an Envelope's bytes start with a description (field 1, length-delimited): a cheap
/// test for the repeats senders send every second (the full parse decides the rest).
[[nodiscard]] inline bool is_description(std::string_view bytes) noexcept {
  return !bytes.empty() && bytes[0] == 0x0A;
}

/// What a feature update says (FeatureUpdate but for its settings and publish time).
struct UpdateContent {
  std::string_view stream_id;
  std::uint32_t session = 0;
  std::uint64_t sequence = 0, capture_time_ns = 0, receive_time_ns = 0;
  double window_fill = 0;
  std::uint32_t window_frames = 0;
  double q1 = 0, qc = 0;
  std::string_view label, raw_label, runner_up;
  double confidence = 0;
  std::span<const std::string> distance_names;  ///< one per distance
  std::span<const double> distances;
  std::uint32_t frames_bridged = 0;
  std::string_view model;  ///< Model::id of the model that labelled it
};
/// Serialises an update into `out` without publish_time_ns, which append_publish_time() adds
/// when the update leaves the node. `scratch` is reused (no allocation once warm).
void encode_update(const UpdateContent& c, const wire::PipelineSettings& settings,
                   wire::FeatureUpdate& scratch, std::string& out);
/// Appends publish_time_ns (field 6) to a serialised update: appending a field to a message is
/// valid protobuf, and the update was serialised without it.
void append_publish_time(std::string& update, std::uint64_t publish_ns);
/// Serialises the 'ended' update of a stream.
void encode_ended(std::string_view stream_id, std::uint32_t session, std::uint64_t last_sequence,
                  std::string_view reason, std::uint64_t publish_ns,
                  const wire::PipelineSettings& settings, wire::FeatureUpdate& scratch,
                  std::string& out);

/// What the status message says of the node's own recording (--record).
struct RecordingContent {
  std::string_view path, error;  ///< error: the last failure ("" if none yet)
  bool failing = false;          ///< the last write failed
  std::uint64_t records = 0, bytes = 0, lost_records = 0, lost_bytes = 0;
};

/// What the status message says.
struct StatusContent {
  std::uint64_t time_ns = 0, frames_in = 0, updates_out = 0, streams_refused = 0,
                streams_closed = 0;
  std::array<std::uint64_t, kDropReasons> drops{};
  std::uint32_t active_streams = 0;
  double max_round_us = 0;
  bool has_latency = false;  ///< the latencies are set (some update left since the last status)
  double latency_p50_us = 0, latency_p90_us = 0, latency_p99_us = 0, latency_max_us = 0;
  std::optional<RecordingContent> recording;  ///< set when the node records
  std::string_view model, previous_model;     ///< Model::id of the current and the previous model
  std::string_view node;                      ///< --nats: the node's name, partitions, fenced
  std::vector<std::uint32_t> partitions;
  std::uint64_t fenced = 0;
  int colocated_cpu = -1;  ///< the CPU shared with ZeroMQ's I/O thread, -1 while free
};
void encode_status(const StatusContent& c, wire::NodeStatus& scratch, std::string& out);

/// Appends v as a protobuf base-128 varint (used where kinespec writes protobuf framing by hand:
/// recording entries, the publish time appended to a batched update).
void append_varint(std::string& out, std::uint64_t v);

/// Reads a base-128 varint at b[pos], advancing pos. False (pos unspecified) if b ends first or
/// the varint is longer than 10 bytes.
[[nodiscard]] bool read_varint(std::string_view b, std::size_t& pos, std::uint64_t& v) noexcept;

/// CLOCK_REALTIME in ns since the epoch (the clock of capture / receive / publish stamps).
[[nodiscard]] std::uint64_t now_ns() noexcept;

}  // namespace kinespec::stream
