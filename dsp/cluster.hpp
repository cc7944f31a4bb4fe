#pragma once
/// \file cluster.hpp
/// Davies-Bouldin index and the leave-one-out nearest-centroid rule over feature points (the
/// study's measures; the node's classifier is classifier.hpp).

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
/// The same rule's outcome per point (1: classified into its own cluster), in row order.
[[nodiscard]] std::vector<char> leave_one_out_outcomes(const Eigen::MatrixXd& points,
                                                       std::span<const int> labels);

}  // namespace kinespec::dsp
