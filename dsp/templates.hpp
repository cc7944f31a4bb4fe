#pragma once
/// \file templates.hpp
/// A few-shot recogniser of a movement's course in time: each example is a template, matched by
/// dynamic time warping. Written from the published method (Taranta et al., "Jackknife: A
/// Reliable Recognizer with Few Samples and Many Modalities", CHI 2017), not from its code:
///  - a course (frames of D values: for the node, the pose in the pelvis frame in body heights
///    and the pelvis velocity) is resampled to n points equally spaced along its path in R^D
///    (as the $-family does), so that its pace does not count, only its shape;
///  - its n - 1 steps are made unit vectors (directions of the path);
///  - two courses are compared by DTW within a Sakoe-Chiba band of `band` x n steps, the local
///    cost of step i against step j being 1 - <a_i, b_j> (0 for the same direction, 2 for the
///    opposite);
///  - the DTW cost is multiplied by two correction factors, each the inverse of a cosine
///    similarity (at least 1): of the per-dimension distances travelled along the path
///    (which joints move, and how much, relative to each other) and of the per-dimension
///    extents (bounding box), so a small movement in the right direction does not match a large
///    one;
///  - each template has a rejection threshold, set at training where the F1 score is highest
///    between positives (the other examples of its movement, and its own example resampled at
///    random points along its path) and negatives (pieces of other movements' examples spliced
///    together: no movement, though made of movements).
/// course_score() and match() allocate nothing once their scratch has grown (make_course
/// does); training is for a few examples (O(templates x (templates + synthetic + negatives) x
/// n x band x D)).

#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

namespace kinespec::dsp {

/// How courses are compared.
struct TemplateSpec {
  std::size_t points = 16;  ///< n: points a course is resampled to (>= 3)
  double band = 0.2;        ///< the DTW band, a fraction of n (0: the diagonal only)
};

/// A course made comparable: its n - 1 unit steps and its two normalised profiles.
struct Course {
  std::vector<double> steps;   ///< (n - 1) x D, row-major; a zero row where the path stops
  std::vector<double> travel;  ///< D: distance travelled per dimension, unit length (or 0s)
  std::vector<double> extent;  ///< D: max - min per dimension, unit length (or 0s)
  double length = 0;           ///< the path's length in R^D before resampling
};

/// Resamples `frames` (rows of `dims` values, at least 1 row) to `points` points equally spaced
/// along the path (linear interpolation between frames; a path of length 0 gives copies of the
/// first frame). `at`, if not empty, gives the points' places as fractions of the path in
/// [0, 1], increasing (the random resampling of training); else they are i / (points - 1).
[[nodiscard]] std::vector<double> resample_path(std::span<const double> frames, std::size_t dims,
                                                std::size_t points,
                                                std::span<const double> at = {});

/// The course of `frames` (rows of `dims` values): resampled, its steps and profiles.
[[nodiscard]] Course make_course(std::span<const double> frames, std::size_t dims,
                                 const TemplateSpec& spec, std::span<const double> at = {});

/// DTW cost of two courses' steps within the band (both n - 1 rows of `dims`), the sum of
/// 1 - <a_i, b_j> along the cheapest warping path from (0, 0) to (n - 2, n - 2). `scratch`
/// holds (n - 1)^2 values after the call (resized if smaller).
[[nodiscard]] double dtw_cost(const Course& a, const Course& b, std::size_t dims,
                              const TemplateSpec& spec, std::vector<double>& scratch);

/// The score of `candidate` against `tmpl`: dtw_cost x 1 / cos(travel) x 1 / cos(extent), each
/// cosine floored at 0.01 (lower is closer; 0 for the same course).
[[nodiscard]] double course_score(const Course& candidate, const Course& tmpl, std::size_t dims,
                                  const TemplateSpec& spec, std::vector<double>& scratch);

/// One example, by movement.
struct TemplateExample {
  int cls = 0;                 ///< its movement (an index the caller gives)
  std::vector<double> frames;  ///< rows of `dims` values: the example's course
  std::size_t dims = 0;
  [[nodiscard]] std::size_t rows() const noexcept { return dims ? frames.size() / dims : 0; }
};

/// The templates of a few examples, each with its rejection threshold.
struct TemplateSet {
  TemplateSpec spec;
  std::size_t dims = 0;
  struct Template {
    int cls = 0;
    Course course;
    double threshold = 0;    ///< a candidate scoring above it is not this movement
    std::size_t frames = 0;  ///< the example's length in frames (how far a stream looks back)
  };
  std::vector<Template> templates;

  /// The best match of a course, or cls -1 if no template accepts it.
  struct Match {
    int cls = -1;
    int tmpl = -1;      ///< the template's index, -1 if none accepted
    double score = 0;   ///< its score (of the best template overall if none accepted)
    double margin = 0;  ///< threshold - score of the accepted template, >= 0
  };
  [[nodiscard]] Match match(const Course& candidate, std::vector<double>& scratch) const;
};

/// Makes a template of every example and sets each threshold (file comment): `synthetic`
/// random resamplings of the template's own example as positives besides the other examples of
/// its movement, and `negatives` splices of 2-3 pieces of other movements' examples, drawn with
/// `seed`. With one movement only, negatives are splices of pieces of its examples reversed in
/// time. Throws std::invalid_argument if an example has no frames or the dims differ.
[[nodiscard]] TemplateSet train_templates(const std::vector<TemplateExample>& examples,
                                          const TemplateSpec& spec, std::size_t synthetic = 24,
                                          std::size_t negatives = 96, std::uint64_t seed = 1);

/// The threshold where F1 of "score <= threshold means positive" is highest over the two sets
/// of scores (ties: the midpoint to the next score above, so that it is not on a sample).
/// Returns +inf if there are no negatives, the lowest score minus 1 if there are no positives.
[[nodiscard]] double best_f1_threshold(std::vector<double> positives,
                                       std::vector<double> negatives);

}  // namespace kinespec::dsp
