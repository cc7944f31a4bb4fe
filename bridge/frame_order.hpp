#pragma once
/// \file frame_order.hpp
/// What a capture system's frame numbers mean for the bridge's streams, judged as the node
/// judges a stream's sequence numbers (stream::SequenceTracker): a frame that comes after a
/// newer one (two datagrams swapped on the way) or twice is dropped, not a new session; only
/// numbers that go back far and stay back (kEpochFrames that follow each other, no frame of
/// the old count between) are the system restarting its measurement or looping its playback:
/// a new session. Before, one swapped NatNet datagram every 3 s restarted every performer of
/// the bridge, and a server whose numbers went back and forth restarted them at every frame.
/// A value type; the bridge loop's thread.

#include <cstdint>

#include "stream/sequence_tracker.hpp"

namespace kinespec::bridge {

class FrameOrder {
 public:
  enum class Verdict {
    take,         ///< the next frame (or one after a gap)
    drop,         ///< late, a duplicate, or an absurd jump ahead: not sent
    new_session,  ///< the numbers went back and stayed back: a new session from this frame on
  };
  /// `rate_hz`: the system's frame rate; `silence_s`: how long a connection may go without a
  /// frame (the furthest ahead a frame may be).
  FrameOrder(double rate_hz, double silence_s)
      : tracker_(stream::SequenceTracker::Limits::for_stream(rate_hz, 0.0, silence_s)) {}
  [[nodiscard]] Verdict next(std::uint64_t number) noexcept {
    const auto v = tracker_.next(number);
    if (v.drop) return Verdict::drop;
    return v.new_epoch ? Verdict::new_session : Verdict::take;
  }
  /// The newest frame taken.
  [[nodiscard]] std::uint64_t last() const noexcept { return tracker_.last(); }

 private:
  stream::SequenceTracker tracker_;
};

}  // namespace kinespec::bridge
