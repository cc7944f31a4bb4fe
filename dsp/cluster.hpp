#pragma once
/// \file cluster.hpp
/// Davies-Bouldin index and the nearest-centroid classifier over feature points.

#include <Eigen/Core>
#include <cstddef>
#include <span>
#include <string>
#include <vector>

namespace kinespec::dsp {

/// Davies-Bouldin index (Davies & Bouldin 1979), the definition of scikit-learn's
/// davies_bouldin_score: with centroids c_i, s_i = mean Euclidean distance of cluster i's points
/// to c_i and M_ij = |c_i - c_j|, DB = mean_i max_{j != i} (s_i + s_j) / M_ij. Coinciding
/// centroids count as infinitely far apart (as scikit-learn does); if every s_i is 0 or every
/// M_ij is 0 the index is 0. Lower is better.
///
/// points: one row per sample. labels: one per row, 0-based cluster ids; every id in
/// 0..max(labels) must occur. Throws std::invalid_argument on a size mismatch, fewer than 2
/// clusters, as many clusters as samples, a missing id, or a non-finite point.
[[nodiscard]] double davies_bouldin(const Eigen::MatrixXd& points, std::span<const int> labels);

/// Per-cluster centroid of the rows of `points` (same validation as davies_bouldin, but one
/// cluster is enough).
[[nodiscard]] Eigen::MatrixXd cluster_centroids(const Eigen::MatrixXd& points,
                                                std::span<const int> labels);

/// Leave-one-out accuracy of the nearest-centroid rule: each point is classified by the
/// centroids of all the other points (its own cluster's centroid without it); the fraction
/// classified into its own cluster. A point that is alone in its cluster counts as wrong (its
/// cluster has no centroid without it). Same validation as cluster_centroids.
[[nodiscard]] double leave_one_out_accuracy(const Eigen::MatrixXd& points,
                                            std::span<const int> labels);

/// A category of the nearest-centroid model: its centroid in the (q1, qc) plane and its spread
/// (root-mean-square distance of its training points to the centroid).
struct Category {
  std::string name;
  Eigen::Vector2d centroid = Eigen::Vector2d::Zero();
  double spread = 0.0;
  std::size_t count = 0;
};

/// The result of classifying one point.
struct Classification {
  int index = -1;                 ///< nearest category, -1 if there is none
  std::vector<double> distances;  ///< Euclidean distance to every category, in model order
};

/// Nearest-centroid classifier. Copyable value; classify() is const and thread-safe.
class NearestCentroid {
 public:
  NearestCentroid() = default;
  explicit NearestCentroid(std::vector<Category> categories);

  /// Learns one centroid and spread per label id; names[i] names id i.
  static NearestCentroid train(const Eigen::MatrixXd& points, std::span<const int> labels,
                               const std::vector<std::string>& names);

  [[nodiscard]] Classification classify(const Eigen::Vector2d& point) const;
  /// Same, writing distances into `distances` (resized only if its size differs: no allocation
  /// on the steady path). Returns the nearest index, -1 for an empty model or a non-finite point.
  int classify(const Eigen::Vector2d& point, std::vector<double>& distances) const noexcept;

  [[nodiscard]] const std::vector<Category>& categories() const noexcept { return categories_; }

 private:
  std::vector<Category> categories_;
};

}  // namespace kinespec::dsp
