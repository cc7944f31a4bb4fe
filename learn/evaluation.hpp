#pragma once
/// \file evaluation.hpp
/// What `kinespec evaluate` measures, as functions: the folds of a cross-validation, one clip's
/// published labels, and the figures over many clips (recall per category, balanced accuracy,
/// clip majority, label changes per minute, the confusion matrix).

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "training.hpp"

namespace kinespec::learn {

/// Which clips a model scores (`test`) and which it is trained on (`train`), by index.
struct Fold {
  std::vector<std::size_t> test, train;
};

/// How clips are held out.
enum class HoldOut {
  nothing,  ///< one fold: every clip scored by a model given, none trained
  take,     ///< leave-one-take-out: every copy of a take held out together
  subject,  ///< leave-one-subject-out, for categories with clips of 2 subjects or more
};

/// The folds of `clips` (in order of their key). Throws std::runtime_error when leaving out
/// subjects has nothing to hold out (no category with two subjects).
[[nodiscard]] std::vector<Fold> make_folds(const std::vector<LabelledWindows>& clips, HoldOut how);

/// One clip as the node would label it: per labelled window the raw and the published label.
struct ClipResult {
  std::string name, category;
  std::vector<std::string> raw, label;
  std::size_t changes = 0;  ///< of the published label
  double labelled_s = 0;
  bool trained_on = false;  ///< the model was trained on this clip
  double rate_hz = 0;
  std::uint64_t first_frame = 0;
};
/// Labels `clip` with `model` (label_clip) and names each class.
[[nodiscard]] ClipResult score_clip(const Model& model, const LabelledWindows& clip);

/// The figures over many clips.
struct Scores {
  std::vector<std::string> categories;  ///< the clips' categories, sorted: the rows
  /// The published labels: the categories, then every other label (still, unknown, categories
  /// no clip has) in order of first appearance: the columns of `confusion`.
  std::vector<std::string> columns;
  std::vector<std::vector<std::size_t>> confusion;  ///< windows, [category][column]
  /// Per category: labelled windows, windows published / raw right, clips with a labelled
  /// window, clips whose most frequent published label is their category (a tie: the first in
  /// name order).
  std::vector<std::size_t> windows, right, right_raw, clips, clips_right;
  double balanced = 0, balanced_raw = 0;  ///< mean recall over categories with windows
  double clip_majority = 0;               ///< over all clips with a labelled window
  double changes_per_minute = 0;          ///< of the published label per labelled minute
  std::size_t changes = 0, clips_trained_on = 0;
  double labelled_s = 0;
  [[nodiscard]] double recall(std::size_t c) const noexcept {
    return windows[c] ? double(right[c]) / double(windows[c]) : 0.0;
  }
  [[nodiscard]] double recall_raw(std::size_t c) const noexcept {
    return windows[c] ? double(right_raw[c]) / double(windows[c]) : 0.0;
  }
};
[[nodiscard]] Scores score(const std::vector<ClipResult>& results);

}  // namespace kinespec::learn
