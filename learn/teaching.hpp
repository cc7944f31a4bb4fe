#pragma once
/// \file teaching.hpp
/// Live teaching: examples of a room's own movements marked on the node's live streams while
/// the performers move, kept in a session folder exactly as they arrived, and a model trained
/// from them that the node switches to without a restart (docs/control.md, "Teaching").
///
/// A session folder DIR holds, per node run, `session-<UTC time>.kspec` (every description the
/// node takes in, once per change, and each stream's frames while an example of it is open)
/// and `session-<UTC time>.ranges.tsv` beside it (one line per example: stream, start, end,
/// label, in seconds from the recording's first record), which `kinespec train DIR` reads like
/// any recording with labelled ranges. Training reads every recording with ranges in DIR, so the
/// examples of earlier sessions count too. A model trained here is saved as DIR/taught-N.json.
///
/// Threading: a TeachingSession is the receiving thread's; train_from_folder() reads only files
/// and may run on any thread while the session goes on writing.

#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "model.hpp"
#include "stream/recording.hpp"
#include "stream/wire.hpp"
#include "training.hpp"

namespace kinespec::learn {

/// One example, open or kept.
struct Example {
  std::string stream, label;
  double start_s = 0, end_s = 0;  ///< from the session recording's first record
  std::uint64_t frames = 0;       ///< frames of the stream kept for it
};

class TeachingSession {
 public:
  /// Creates DIR if needed and this session's recording and ranges file in it. Throws
  /// std::runtime_error naming the path that cannot be made.
  explicit TeachingSession(std::string dir);

  /// Every envelope the node takes in (after any signature is checked), with its receive time:
  /// a description is kept when it differs from the last one kept of its stream, a frame when an
  /// example of its stream is open. Cheap otherwise (a byte test and, with an example open, a
  /// peek at the stream id).
  /// `stream_id` and `description`: what the node read of the envelope on its way in
  /// (stream::peek_envelope), not read again here.
  void offer(std::string_view envelope, std::uint64_t receive_ns, std::string_view stream_id,
             bool description);
  /// The same, reading the envelope itself.
  void offer(std::string_view envelope, std::uint64_t receive_ns) {
    const auto peek = stream::peek_envelope(envelope);
    offer(envelope, receive_ns, peek.stream_id, peek.description);
  }
  /// Writes what offer() kept since the last call (once per receive round, one write()). Never
  /// throws: a failing disk is logged, and the examples open meanwhile are refused at stop().
  void flush() noexcept;

  /// Opens an example of `label` on `stream`: its frames from the next one on are kept. Throws
  /// std::runtime_error if one is open on that stream, the label is not one a model can have,
  /// or no description of the stream has arrived yet (its sender resends it every second or so).
  void start(const std::string& stream, const std::string& label);
  /// Closes the example open on `stream` and adds its line to the ranges file. Throws
  /// std::runtime_error if none is open, no frame of it came meanwhile, or the disk failed
  /// (nothing is kept then).
  Example stop(const std::string& stream);
  /// Forgets this session's last example (its line leaves the ranges file; its frames stay in
  /// the recording, unused). Throws std::runtime_error if there is none.
  Example undo();

  /// JSON text: {"dir", "recording", "open": [{"stream", "label", "frames", "seconds"}],
  /// "examples": [{"stream", "label", "start_s", "end_s", "frames"}] (this session's),
  /// "labels": {LABEL: {"examples", "seconds"}} (over every ranges file in DIR)}.
  [[nodiscard]] std::string state_json(std::uint64_t now_ns) const;
  [[nodiscard]] const std::string& dir() const noexcept { return dir_; }
  [[nodiscard]] const std::string& recording_path() const noexcept { return recording_path_; }

 private:
  struct Open {
    Example example;
    std::uint64_t opened_ns = 0, first_ns = 0, last_ns = 0;
    bool damaged = false;  ///< a flush failed while it was open
  };
  [[nodiscard]] double seconds_since_t0(std::uint64_t ns) const noexcept;
  void write_ranges() const;  // the whole file, replacing it (undo)
  void append_range(const Example& e) const;

  std::string dir_, recording_path_, ranges_path_;
  stream::RecordingWriter writer_;
  std::uint64_t t0_ = 0;  // receive time of the first record, 0 before it
  std::map<std::string, std::string, std::less<>> last_description_;
  std::map<std::string, Open, std::less<>> open_;
  std::vector<Example> examples_;
  std::string error_;  // the last failed flush
};

/// What train_from_folder() made.
struct TaughtModel {
  Model model;       ///< as loaded from `path` (its id is taught-N:HASH)
  std::string path;  ///< DIR/taught-N.json
  std::size_t examples = 0;
  double seconds = 0;  ///< wall time of the training
};

/// Trains a model from every recording with ranges in `dir` (the node's pipeline settings in
/// `options.settings`) and saves it as the next DIR/taught-N.json. Throws std::runtime_error
/// saying what is missing (fewer than two movements with a usable window) or unreadable.
[[nodiscard]] TaughtModel train_from_folder(const std::string& dir, const ModelOptions& options);

/// The options live teaching trains with unless told otherwise: the few-shot embedding and a
/// held-out 'unknown' radius (docs/teaching.md).
[[nodiscard]] ModelOptions few_shot_options(const PipelineSettings& settings);

/// At most this many takes of every movement are few examples: `kinespec train` and `evaluate`
/// then train with the few-shot options unless told what to use (docs/teaching.md).
inline constexpr std::size_t kFewExamples = 5;

/// The most takes of any one category among `clips` (a take's copies and alternates once).
[[nodiscard]] std::size_t most_takes_per_category(const std::vector<LabelledWindows>& clips);

/// `o` with the few-shot embedding, part weights and 'unknown' radius (the rest kept), if
/// `clips` has at most kFewExamples takes of each category; whether it was changed.
bool use_few_shot_options_if_few(ModelOptions& o, const std::vector<LabelledWindows>& clips);

}  // namespace kinespec::learn
