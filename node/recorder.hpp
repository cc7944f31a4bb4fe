#pragma once
/// \file recorder.hpp
/// The node's recording (--record FILE.kspec): every envelope it takes in, exactly as received,
/// written once a round with one write(). A recording that cannot be written (a full disk, a
/// file size limit) never stops the analysis: the failure is logged once, what is not recorded
/// meanwhile is counted (and said in the status), the file is tried again every kRetry and
/// resumes by itself when it can be written (cut back to its last whole record first: it never
/// holds a torn one). The receiving thread's; the counters may be read from any thread.

#include <atomic>
#include <chrono>
#include <cstdint>
#include <string>
#include <string_view>

#include "stream/recording.hpp"
#include "stream/wire.hpp"

namespace kinespec::node {

class Recorder {
 public:
  static constexpr std::chrono::seconds kRetry{5};
  /// Creates (or truncates) `path`. Throws std::runtime_error naming it.
  explicit Recorder(std::string path);

  /// An envelope taken in at receive_ns: recorded, or counted as lost while writes fail.
  void add(std::uint64_t receive_ns, std::string_view envelope) noexcept;
  /// A message that was not an envelope: counted, not recorded.
  void not_an_envelope() noexcept { not_recorded_.fetch_add(1, std::memory_order_relaxed); }
  /// Writes what add() took this round (at most every kRetry while writes fail).
  void flush() noexcept;
  /// The last try and an fsync (the node's end).
  void finish() noexcept;

  [[nodiscard]] stream::RecordingContent status() const noexcept;
  [[nodiscard]] std::uint64_t recorded() const noexcept { return recorded_.load(); }
  [[nodiscard]] std::uint64_t not_recorded() const noexcept { return not_recorded_.load(); }
  [[nodiscard]] std::uint64_t lost_records() const noexcept { return lost_records_.load(); }
  [[nodiscard]] std::uint64_t lost_bytes() const noexcept { return lost_bytes_.load(); }
  [[nodiscard]] const std::string& path() const noexcept { return path_; }

 private:
  std::string path_;
  stream::RecordingWriter writer_;
  std::atomic<std::uint64_t> recorded_{0}, not_recorded_{0}, lost_records_{0}, lost_bytes_{0};
  bool failed_ = false;                           // the last flush failed
  std::string error_;                             // the last failure
  std::chrono::steady_clock::time_point retry_{};  // not before this again
};

}  // namespace kinespec::node
