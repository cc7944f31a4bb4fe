#pragma once
/// \file sequence_tracker.hpp
/// The sequence numbers of one stream (one session): which frame is new, which a duplicate, late,
/// an absurd jump, or the sign of a sender that seeked, or counts again from 0, and goes on from
/// there (a new epoch). A value type with no
/// I/O; the shard asks it about every frame before the pipeline sees it.

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <optional>

#include "wire.hpp"

namespace kinespec::stream {

class SequenceTracker {
 public:
  struct Limits {
    /// Missing frames up to this many are bridged (interpolated); more restart the window.
    std::uint64_t max_bridge = 0;
    /// Further back than this is far (not a datagram overtaken on the way): refused, and taken
    /// only as a new epoch (a sender that seeked back, or counts from 0 again without a new
    /// session: one low number alone is never a restart, or a replayed frame would be one).
    std::uint64_t restart_jump = 0;
    /// The furthest ahead a frame may be: as many frames as a stream may be silent before it is
    /// closed. Further is refused (sequence_jump), and adopted only as a new epoch.
    std::uint64_t max_jump = 0;
    /// The limits of a stream at `rate_hz` (docs/pipeline.md).
    static Limits for_stream(double rate_hz, double max_bridge_s, double stream_timeout_s) {
      Limits l;
      l.max_bridge = static_cast<std::uint64_t>(std::floor(max_bridge_s * rate_hz));
      l.restart_jump = static_cast<std::uint64_t>(std::ceil(2.0 * rate_hz));
      l.max_jump =
          static_cast<std::uint64_t>(std::ceil((std::max(stream_timeout_s, 1.0) + 1.0) * rate_hz));
      return l;
    }
  };

  /// Refused frames far from the stream (ahead by more than max_jump, or behind by more than
  /// restart_jump) that run on one after another (each at most max_bridge + 1 past the one
  /// before) this many times are a new epoch: the sender seeked (QTM's or Motive's playback,
  /// a recording cut) and goes on from there. The next of them is accepted and the window
  /// restarts. One forged far frame, or far frames that do not follow each other, never are.
  static constexpr unsigned kEpochFrames = 8;

  /// What to do with a frame.
  struct Verdict {
    std::optional<DropReason> drop;  ///< set: refuse the frame (duplicate, late, sequence_jump)
    bool restart_window = false;     ///< accepted, but the window starts again
    bool new_epoch = false;          ///< accepted as the start of a new epoch (restart_window)
    unsigned missing = 0;            ///< accepted after this many missing frames (to bridge)
  };

  SequenceTracker() = default;
  explicit SequenceTracker(Limits l) : limits_(l) {}

  /// Judges frame `seq` and, unless it is dropped, takes it as the stream's newest.
  [[nodiscard]] Verdict next(std::uint64_t seq) noexcept {
    Verdict v;
    if (have_) {
      if (seq == last_) return {DropReason::duplicate};
      if (seq < last_) {
        const std::uint64_t back = last_ - seq;
        if (back < 64 && ((seen_ >> back) & 1)) {
          return {DropReason::duplicate};
        } else if (back > limits_.restart_jump && !far(seq)) {
          return {DropReason::late};  // (a new epoch behind, not yet)
        } else if (back > limits_.restart_jump) {
          v.restart_window = v.new_epoch = true;
          seen_ = 0;
        } else {
          return {DropReason::late};
        }
      } else if (seq - last_ > limits_.max_jump) {
        if (!far(seq)) return {DropReason::sequence_jump};
        v.restart_window = v.new_epoch = true;
        seen_ = 0;
      } else {
        const std::uint64_t gap = seq - last_ - 1;
        if (gap > limits_.max_bridge)
          v.restart_window = true;
        else
          v.missing = static_cast<unsigned>(gap);
        const std::uint64_t shift = seq - last_;
        seen_ = shift >= 64 ? 0 : seen_ << shift;
      }
    }
    last_ = seq;
    have_ = true;
    seen_ |= 1;
    run_ = 0;
    return v;
  }

  /// The newest frame accepted (0 before any).
  [[nodiscard]] std::uint64_t last() const noexcept { return last_; }
  [[nodiscard]] const Limits& limits() const noexcept { return limits_; }

 private:
  Limits limits_;
  /// A far frame: true when it completes a run of kEpochFrames far frames that follow each
  /// other (the epoch is adopted), false while the run is shorter.
  bool far(std::uint64_t seq) noexcept {
    if (run_ > 0 && seq > run_last_ && seq - run_last_ <= limits_.max_bridge + 1)
      ++run_;
    else
      run_ = 1;
    run_last_ = seq;
    return run_ > kEpochFrames;
  }

  bool have_ = false;
  std::uint64_t last_ = 0;
  std::uint64_t seen_ = 0;      // bit k: last_ - k was accepted (k < 64)
  unsigned run_ = 0;            // far frames in a row that follow each other
  std::uint64_t run_last_ = 0;  // the latest of them
};

}  // namespace kinespec::stream
