#pragma once
/// \file report.hpp
/// What happened when in a recorded rehearsal: every performer's recorded sessions streamed and
/// labelled exactly as the node does (SessionStreamer, Labeller), summed per label. Times are
/// seconds from the recording's first record, as in a ranges file (training.hpp), so a stretch
/// the report shows can be written there as an example.

#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "model.hpp"

namespace kinespec::learn {

/// A stretch of time one (smoothed) label held.
struct LabelSpan {
  std::string label;
  double start_s = 0, end_s = 0;  ///< receive times of its first and last update
};

/// Mean and standard deviation (population) of the finite values added.
struct LevelStats {
  std::size_t n = 0;
  double sum = 0, sum2 = 0;
  void add(double x) noexcept {
    if (!std::isfinite(x)) return;
    ++n;
    sum += x;
    sum2 += x * x;
  }
  [[nodiscard]] double mean() const noexcept { return n ? sum / double(n) : NAN; }
  [[nodiscard]] double sd() const noexcept;
};

/// One label of one performer: time spent (updates x the update period) and feature levels.
struct LabelTime {
  std::string label;
  double seconds = 0;
  std::size_t updates = 0;
  LevelStats q1, qc;
};

/// One session of one stream.
struct PerformerReport {
  std::string stream;
  std::uint32_t session = 0;
  double start_s = 0, end_s = 0;  ///< its first and last frame
  std::size_t updates = 0;        ///< labelled updates (window full enough)
  std::vector<LabelSpan> spans;   ///< in time order
  std::vector<LabelTime> labels;  ///< most time first
};

struct RecordingReport {
  std::string recording, model;
  double duration_s = 0;                    ///< first to last record
  std::vector<PerformerReport> performers;  ///< by stream id, then session
  /// Sessions that could not be streamed (no description, a skeleton no profile matches) and the
  /// recording's damaged ranges, one line each naming the file.
  std::vector<std::string> problems;
};

/// Reads the recording at `path` (twice, holding an index and one session's frame places in
/// memory, not its frames) and labels every session with `model`. Throws std::runtime_error if
/// it is not a recording.
[[nodiscard]] RecordingReport report_recording(const std::string& path, const Model& model);

}  // namespace kinespec::learn
