#pragma once
/// \file bridge_loop.hpp
/// The one loop every bridge runs, whatever the capture system: connect (an outage is logged
/// once and tried again every second, an unresolvable host too, since a name can come up
/// later), read the skeleton definitions, make one SkeletonStream per skeleton (a new session),
/// then take frames until the connection is over, and connect again. A system says what its
/// protocol means through CaptureSystem; the loop decides what it means for the streams:
/// - frame numbers that go back and stay back (the system restarted its measurement, or its
///   playback looped: FrameOrder) are a new session of every stream in place: each description
///   is sent again before the next frame, the capture clock is taken again; the connection
///   stays. A frame that comes late (swapped on the way) or twice is dropped and counted;
/// - a connection that is over (closed, broken framing, definitions that changed, or no frame
///   for kSilence, the same for every system) is logged with the reason and opened again at
///   once; a connection that cannot be opened is tried again after kReconnectPeriod;
/// - two skeletons whose names make the same stream id (`A b`, `A_b`), and skeletons beyond
///   kMaxSkeletons, are refused with a warning: their frames are not sent.
/// The counters, the status line and the added latency are the Sender's.

#include <atomic>
#include <chrono>
#include <cstdint>
#include <functional>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "sender.hpp"
#include "skeleton_stream.hpp"
#include "stream/transport.hpp"

namespace kinespec::bridge {

/// How long the loop waits before it tries a capture system again.
inline constexpr std::chrono::seconds kReconnectPeriod{1};
/// A connection without a frame for this long is over (a server that went silent, open or
/// not; a server that stays silent is logged once).
inline constexpr std::chrono::seconds kSilence{3};
/// Skeletons sent per bridge; the rest of a larger definition are refused with a warning.
inline constexpr std::size_t kMaxSkeletons = 256;

/// A skeleton as a system defines it.
struct SkeletonDefinition {
  std::string name;
  std::vector<SegmentDef> segments;
};

/// What a connection to a system found: its skeletons, in the order frames index them.
struct Definitions {
  std::vector<SkeletonDefinition> skeletons;
  double rate_hz = 0;
  AxisConversion axes;
  bool local = false;   ///< segments relative to their parent (SkeletonStream::set_local)
  std::string source;   ///< the description's source prefix, e.g. "qtm host:port"
  std::string summary;  ///< logged when the session starts
};

/// One skeleton of a system frame: its index in Definitions::skeletons and its segments (empty:
/// not tracked in this frame, nothing is sent).
struct SkeletonSample {
  std::size_t skeleton = 0;
  std::span<const SegmentSample> segments;
};

/// One frame of the system: its number, its own timestamp where the protocol has one, when its
/// bytes arrived (CLOCK_REALTIME ns), and its skeletons.
struct SystemFrame {
  std::uint64_t number = 0;
  std::optional<std::int64_t> system_ns;
  std::uint64_t arrived_ns = 0;
  std::vector<SkeletonSample> skeletons;
};

/// A capture system's protocol: the bytes and what they mean, no sessions, streams or retries.
class CaptureSystem {
 public:
  virtual ~CaptureSystem() = default;
  /// host:port, for the log.
  [[nodiscard]] virtual std::string where() const = 0;
  /// Connects and reads the definitions (no skeleton defined is a failure); std::nullopt with
  /// `why` when it cannot (the loop tries again). Returns soon after `stop`.
  virtual std::optional<Definitions> open(const std::atomic<bool>& stop, std::string& why) = 0;
  /// Waits up to ~100 ms for data and hands every whole frame to `on_frame` (counting packets
  /// and dropped ones in `out`). Returns false when the connection is over, `why` saying why
  /// (the loop opens it again).
  virtual bool read(Sender& out, const std::function<void(const SystemFrame&)>& on_frame,
                    std::string& why) = 0;
};

struct BridgeOptions {
  std::string id_prefix;     ///< stream id = prefix + skeleton name
  double body_height_m = 0;  ///< 0: estimated per skeleton from its first frame
  double status_interval_s = 1;
};

/// Runs `system` until `stop`, sending its skeletons' frames to `sink`.
void run_bridge(CaptureSystem& system, const BridgeOptions& options, stream::Sink& sink,
                const std::atomic<bool>& stop,
                const std::function<void(const BridgeCounters&)>& status);

}  // namespace kinespec::bridge
