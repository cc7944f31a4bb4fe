#pragma once
/// \file classifier.hpp
/// The category classifier of the label embedding: nearest centroid in a standardised space,
/// optionally after a shrinkage-LDA projection, with a posterior for the confidence.
///
/// From a full embedding x (embedding.hpp), the classifier takes the dimensions `indices`,
/// standardises them, z_i = (x_i - mean_i) / scale_i (training mean; standard deviation over
/// the dimension's weight, 1 unless ClassifierSpec::weights says),
/// projects y = W^T z (W = identity without LDA) and measures the Euclidean distance d_c from y
/// to each category centroid. Posterior: p_c proportional to exp(-d_c^2 / (2 within_var)),
/// within_var the mean per-dimension within-category variance of the training windows in that
/// space (1 after LDA, whose W whitens the within-category scatter).
///
/// Training (train()): a category's centroid is the mean of its groups' (clips') mean points,
/// so each clip counts once however long; its spread is the RMS distance of all its windows to
/// the centroid; the held-out radius a quantile of the distances of each clip's windows to the
/// centroid of its category's other clips. Shrinkage LDA: S_w the pooled within-category covariance
/// of the windows about their centroids, shrunk towards a multiple of the identity, S = (1 - a) S_w
/// + a (trace(S_w) / d) I; S_b the covariance of the centroids about their mean (categories
/// weighted equally); W the C - 1 leading generalised eigenvectors of S_b w = lambda S w,
/// normalised to w^T S w = 1.

#include <Eigen/Core>
#include <span>
#include <string>
#include <vector>

namespace kinespec::dsp {

/// Per category the mean of its groups' (clips') mean rows of `z` over `rows` (every clip counts
/// once, however many windows it has), and how many groups each category has; a category without
/// rows has a zero row and 0 groups. labels[r] in [0, categories).
struct GroupMeans {
  Eigen::MatrixXd centroids;  ///< categories x z.cols()
  Eigen::VectorXd groups;     ///< per category
};
[[nodiscard]] GroupMeans mean_of_group_means(const Eigen::MatrixXd& z, std::span<const int> labels,
                                             std::span<const int> groups,
                                             std::span<const Eigen::Index> rows,
                                             Eigen::Index categories);

struct ClassifierSpec {
  std::vector<int> indices;  ///< dimensions of the full embedding used (non-empty)
  bool lda = true;           ///< project with shrinkage LDA before the nearest centroid
  double shrinkage = 0.1;    ///< a in [0, 1]
  /// > 0: calibrate held_out_radius for this rate of held-out windows beyond it, in (0, 1)
  double false_unknown = 0;
  /// Per index (empty: all 1) the weight of that dimension in the standardised space:
  /// scale_i = (standard deviation of dimension i) / weights_i, finite and > 0. Without LDA it
  /// weighs the dimension's share of the distance; with LDA, whose projection whitens the
  /// within-category scatter whatever the scales, it acts through the shrinkage target: a
  /// dimension of weight w gets 1/w^2 of the identity's share (the trace / d term) of the others.
  std::vector<double> weights = {};
};

/// A trained classifier: a copyable value, classify() is const and thread-safe.
struct EmbeddingClassifier {
  std::vector<std::string> names;   ///< categories
  std::vector<int> indices;         ///< into the full embedding
  Eigen::VectorXd mean, scale;      ///< standardisation, one per index (scale > 0)
  Eigen::MatrixXd projection;       ///< indices x dims; identity without LDA
  Eigen::MatrixXd centroids;        ///< categories x dims
  Eigen::VectorXd spreads;          ///< per category, RMS distance of its training windows
  std::vector<std::size_t> counts;  ///< training windows per category
  double within_var = 1.0;          ///< posterior temperature (see file comment), > 0
  /// The distance that `1 - false_unknown` of the windows of clips held out of their own
  /// category lie within (each take's windows against the centroid of the category's other
  /// takes, in the trained projection): how far a new take of a known category falls, where
  /// the spreads say how far the training windows fall. 0: not calibrated (no category has two
  /// clips, or not asked).
  double held_out_radius = 0;
  std::size_t held_out_windows = 0;  ///< the windows it was calibrated on

  /// Throws std::invalid_argument on sizes that do not fit together, non-finite values,
  /// scale <= 0, within_var <= 0 or an index outside [0, full_dims).
  void validate(std::size_t full_dims) const;
  [[nodiscard]] std::size_t categories() const noexcept { return names.size(); }
  [[nodiscard]] std::size_t dims() const noexcept { return std::size_t(projection.cols()); }
  /// RMS distance of every training window to its category's centroid: sqrt(within_var dims).
  [[nodiscard]] double pooled_spread() const noexcept;

  /// Working space for classify(), made once by make_scratch() (no allocation per call).
  struct Scratch {
    Eigen::VectorXd z, y;
  };
  [[nodiscard]] Scratch make_scratch() const {
    return {Eigen::VectorXd(Eigen::Index(indices.size())), Eigen::VectorXd(projection.cols())};
  }
  /// Nearest category of a full embedding, -1 if a used value is not finite or `scratch` is not
  /// this classifier's make_scratch() (then every distance is +inf). `distances` must have
  /// categories() elements.
  int classify(std::span<const double> embedding, Scratch& scratch,
               std::span<double> distances) const noexcept;
  /// The posterior of each category from classify()'s distances (sums to 1).
  void posterior(std::span<const double> distances, std::span<double> p) const noexcept;

  /// Learns from the rows of `x`: column j holds embedding dimension spec.indices[j] (x is
  /// taken by value and standardised in place); labels[r] in [0, names.size()) and every
  /// category present; groups[r] the clip of row r. `takes` (empty: each clip its own): the
  /// take of row r's clip; the held-out radius deals whole takes to its folds, so copies of a
  /// take (another format, a tempo copy) never calibrate each other. Throws
  /// std::invalid_argument on mismatched sizes, non-finite values, a missing category or fewer
  /// than 2 categories.
  static EmbeddingClassifier train(Eigen::MatrixXd x, std::span<const int> labels,
                                   std::span<const int> groups,
                                   const std::vector<std::string>& names,
                                   const ClassifierSpec& spec, std::span<const int> takes = {});
};

}  // namespace kinespec::dsp
