#pragma once
/// \file replay.hpp
/// Streams recorded motion as if live: clips (one performer each) and .kspec recordings, all
/// concurrently, each event sent at start + offset / speed on an absolute schedule (no drift:
/// a late event does not delay the ones after it).

#include <atomic>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "mocap/feature_input.hpp"
#include "recording.hpp"
#include "transport.hpp"
#include "wire.hpp"

namespace kinespec::stream {

/// One source of timed messages. Offsets are in ns from the start of the replay at speed 1.
class Track {
 public:
  virtual ~Track() = default;
  /// Offset of the next event, or std::nullopt when the track is done.
  [[nodiscard]] virtual std::optional<std::uint64_t> next_offset_ns() const = 0;
  /// Encodes the next event into `out` and advances. `now_ns` is the send time (CLOCK_REALTIME).
  /// Returns true if the event is a frame (false for a description).
  virtual bool next(std::string& out, std::uint64_t now_ns) = 0;
  [[nodiscard]] virtual std::string name() const = 0;
  [[nodiscard]] virtual std::uint64_t frames_sent() const = 0;
  [[nodiscard]] virtual std::uint64_t frames_total() const = 0;  ///< one pass
  [[nodiscard]] virtual double duration_s() const = 0;           ///< one pass
};

/// A clip as one performer: its world joint positions and root orientation per frame, frame n
/// at n / rate, the description at 0 and every second, sequence numbers from 0, capture time =
/// send time. With `loop`, passes repeat (sequence numbers keep counting) and each pass after
/// the first is a new session (the track's session id plus the pass number, its description
/// sent before its first frame): the node starts the window again rather than analyse the jump
/// from the clip's last frame to its first as movement. The session id is random per track.
[[nodiscard]] std::unique_ptr<Track> make_clip_track(const mocap::LoadedClip& clip,
                                                     const std::string& stream_id, bool loop);

/// A recording: every record sent at its receive time minus the first record's, payloads as
/// recorded (so sequence numbers and capture times are those recorded). With `loop`, each pass
/// after the first adds the pass number to every session id, so a node sees a restarted sender
/// rather than a flood of old sequence numbers. The records are read from the file as they are
/// sent (what the track holds is `index`: a recording of hours replays in a few MB); next()
/// throws std::runtime_error naming the file if a record can no longer be read.
[[nodiscard]] std::unique_ptr<Track> make_recording_track(const std::string& path,
                                                          RecordingIndex index, bool loop);

struct ReplayStats {
  std::uint64_t sent = 0;
  std::uint64_t frames = 0;
  std::uint64_t not_sent = 0;  ///< the sink refused (high-water mark / buffer full)
  double max_lateness_ms = 0;  ///< worst send time minus scheduled time
};

/// Runs every track to its end (or until `stop` becomes true). speed > 0 scales time
/// (2 = twice as fast); speed == 0 sends as fast as possible. `status` is called about once a
/// second with the elapsed seconds. Called from one thread.
ReplayStats run_replay(std::vector<std::unique_ptr<Track>>& tracks, Sink& sink, double speed,
                       const std::atomic<bool>& stop,
                       const std::function<void(double elapsed_s)>& status = {});

/// The stream description of a clip (joint names from its skeleton, units, rate, body height).
[[nodiscard]] StreamInfo describe_clip(const mocap::LoadedClip& clip, const std::string& stream_id,
                                       std::uint32_t session);

}  // namespace kinespec::stream
