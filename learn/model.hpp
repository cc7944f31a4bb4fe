#pragma once
/// \file model.hpp
/// The motion-category model: the pipeline settings it was trained with, the label embedding's
/// parts and the classifier over them (dsp/classifier.hpp), the 'still' / 'unknown' rules and the
/// temporal smoothing. Stored as JSON (format "kinespec-model/2"; docs/labels.md, "The model file").
///
/// Labelling a window (the raw label):
///   - ""        the window is less than min_fill full (warming up);
///   - "still"   the window's mean speed is below still_speed (body heights per second), or its
///               posture spread (PipelineOutput::posture_spread: RMS standard deviation of
///               the joint coordinates over the window) is below still_spread (body heights; marker
///               jitter keeps the speed of a standing body well above zero), or the spectrum is
///               zero (q1 = -inf): nobody moves, whatever the nearest centroid;
///   - "unknown" the nearest centroid is farther than the held-out radius (with false_unknown:
///               the distance within which 1 - false_unknown of the windows of training clips
///               fall from the centroid of their category's other clips), or else farther than
///               unknown_factor x that category's spread
///               (RMS distance of its training windows), the spread taken as at least the
///               pooled spread of all categories (a tight category such as run would otherwise
///               call most new takes unknown); either at least min_spread: unlike anything the
///               model saw;
///   - else the nearest category's name.
/// The published label is the raw label smoothed over time (dsp/label_smoother.hpp) over the
/// classes categories..., still, unknown; "" resets it.

#include <array>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "dsp/classifier.hpp"
#include "dsp/embedding.hpp"
#include "dsp/label_smoother.hpp"
#include "performer.hpp"

namespace kinespec::learn {

/// A movement's name is at most this long (bytes of UTF-8).
inline constexpr std::size_t kMaxLabelBytes = 64;

/// Why `label` cannot name a category ("" if it can): empty, longer than kMaxLabelBytes, not
/// UTF-8, with a control character or '/', or a name the labeller keeps for itself ("still",
/// "unknown"). The answer shows the label printable (text.hpp): it never holds its bad bytes.
[[nodiscard]] std::string label_problem(std::string_view label);

/// A model holds at most this many categories: its cost a frame grows with them (the node
/// labels every stream's every window), and no room teaches hundreds of movements.
inline constexpr std::size_t kMaxCategories = 256;

/// A model file is at most this big (the shipped one is 34 KB; a node takes control requests
/// of up to 64 MiB, the model and its name).
inline constexpr std::size_t kMaxModelBytes = 60u << 20;

/// How a model is made and applied: what `kinespec train` is told, what the model file keeps.
struct ModelOptions {
  PipelineSettings settings;
  /// what the classifier reads of the embedding (docs/labels.md, "The label embedding")
  std::vector<dsp::EmbeddingPart> parts = {dsp::EmbeddingPart::features,
                                           dsp::EmbeddingPart::posture_mean,
                                           dsp::EmbeddingPart::joint_speed};
  /// weights of parts in the classifier's standardised space (ClassifierSpec::weights); a part
  /// not named weighs 1. The model's scales hold them; kept for what it was trained with.
  std::vector<dsp::PartWeight> part_weights;
  bool lda = true;         ///< shrinkage LDA before the nearest centroid
  double shrinkage = 0.1;  ///< [0, 1]
  double unknown_factor = 3.0;
  /// > 0: 'unknown' beyond the classifier's held-out radius, calibrated at training for this
  /// rate of held-out windows of known categories called unknown (where no category has two
  /// clips, the spread rule); 0: beyond unknown_factor x the spread
  double false_unknown = 0;
  double still_speed = 0.05;    ///< body heights per second
  double still_spread = 0.002;  ///< body heights
  double min_spread = 0.05;
  dsp::SmoothingSpec smoothing;
};

struct Model : ModelOptions {
  dsp::EmbeddingClassifier classifier;
  /// Per category (classifier order) the mean of its clips' mean (q1, qc): where it lies in the
  /// feature plane the study and the dashboard draw. Empty in a model without them.
  std::vector<std::array<double, 2>> feature_centroids;
  /// Per segment of Proportions the [min, max] over the training clips' skeletons (empty in a
  /// model without them, e.g. one taught from recordings only).
  std::vector<std::array<double, 2>> proportion_range;
  std::vector<std::string> clips;  ///< "category/file" of every training clip
  std::string trained_with;        ///< the command line that made it

  /// What names this model in every update: its file's name and a hash of its bytes
  /// ("room:3fa9c2d10b7e4415"), set by load() and parse(); "" for a model trained in memory.
  std::string id;

  /// Throws std::runtime_error "FILE: ..." on unreadable JSON, a missing field, a wrong or old
  /// format tag (with what to do) or invalid values.
  static Model load(const std::string& path);
  /// The same from the file's text (a model sent over the node's control socket); `name` is
  /// the file's path or name, in errors and in the id.
  static Model parse(std::string_view text, const std::string& name);
  /// A model file's bytes, for parse() (or to send them to a node). Throws std::runtime_error
  /// "FILE: cannot open model file".
  static std::string read_file(const std::string& path);
  void save(const std::string& path) const;

  /// Empty if `s` produces the same features as the model's settings (filter, order, cut-off,
  /// ripple for Chebyshev, window, k1, k2); else a sentence naming each difference.
  [[nodiscard]] std::string mismatch(const PipelineSettings& s) const;

  /// "" when every segment of `p` lies within kProportionSlack of the training skeletons' range
  /// (or the model has none); else which segments do not, e.g. "left forearm 0.01 of the body
  /// height, the model's skeletons 0.14-0.17". Skeletons that far from every training skeleton
  /// have a role on the wrong joint, or a proportion no model of these clips can place.
  [[nodiscard]] std::string unlike_skeleton(const Proportions& p) const;
  static constexpr double kProportionSlack = 1.5;  ///< below min / 1.5 or above max x 1.5

  [[nodiscard]] std::size_t categories() const noexcept { return classifier.names.size(); }
  /// The embedding parts a pipeline must compute for this model.
  [[nodiscard]] dsp::PartMask needed_parts() const noexcept { return dsp::PartMask::of(parts); }
  /// The label classes in smoothing order: the categories, then "still", then "unknown".
  [[nodiscard]] const std::string& class_name(int cls) const noexcept;
  [[nodiscard]] int still_class() const noexcept { return int(categories()); }
  [[nodiscard]] int unknown_class() const noexcept { return int(categories()) + 1; }
};

/// The 'still' rule of the file comment.
[[nodiscard]] bool is_still(double mean_speed, double posture_spread, const dsp::Features& f,
                            double still_speed, double still_spread) noexcept;

/// One window's labels, valid until the Labeller's next call.
struct WindowLabel {
  int raw = -1;                       ///< raw class (Model::class_name), -1 = "" (warming up)
  int smoothed = -1;                  ///< published class, -1 = ""
  int runner_up = -1;                 ///< the class with the second most evidence, -1 if none
  double confidence = 0;              ///< smoothed evidence of the published class, [0, 1]
  double raw_confidence = 0;          ///< posterior of the nearest category for this window alone
  std::span<const double> distances;  ///< to every category, in the classifier's space
};

/// The labelling of one stream: the classifier's scratch and the smoothing state. Owned by the
/// stream (one thread at a time); label() never allocates. The model must outlive it.
class Labeller {
 public:
  /// `update_interval_s`: hop / rate of the stream (> 0).
  Labeller(const Model& model, double update_interval_s);
  /// Labels an update's window (`out.update`; without one the last labels are returned as
  /// they are). A window below the model's settings.min_fill (it learned from windows at least
  /// that full and knows no emptier ones; a node uses a model only with its own min_fill) is ""
  /// and resets the smoothing.
  const WindowLabel& label(const PipelineOutput& out) noexcept;
  void reset() noexcept { smoother_.reset(); }

 private:
  const Model* model_;
  dsp::EmbeddingClassifier::Scratch scratch_;
  std::vector<double> distances_, posterior_, classes_;
  std::vector<double> unknown_radius_;  // per category
  dsp::LabelSmoother smoother_;
  WindowLabel result_;
};

}  // namespace kinespec::learn
