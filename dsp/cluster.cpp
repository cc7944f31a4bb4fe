#include "cluster.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace kinespec::dsp {
namespace {

int check_labels(const Eigen::MatrixXd& points, std::span<const int> labels) {
  if (static_cast<std::size_t>(points.rows()) != labels.size()) {
    throw std::invalid_argument("cluster: " + std::to_string(points.rows()) + " points but " +
                                std::to_string(labels.size()) + " labels");
  }
  if (labels.empty()) throw std::invalid_argument("cluster: no points");
  if (!points.allFinite()) throw std::invalid_argument("cluster: a point is NaN or infinite");
  const int k = *std::max_element(labels.begin(), labels.end()) + 1;
  if (*std::min_element(labels.begin(), labels.end()) < 0) {
    throw std::invalid_argument("cluster: negative label");
  }
  std::vector<int> seen(static_cast<std::size_t>(k), 0);
  for (int l : labels) seen[static_cast<std::size_t>(l)] = 1;
  for (int i = 0; i < k; ++i) {
    if (!seen[static_cast<std::size_t>(i)]) {
      throw std::invalid_argument("cluster: label " + std::to_string(i) + " has no point");
    }
  }
  return k;
}

}  // namespace

Eigen::MatrixXd cluster_centroids(const Eigen::MatrixXd& points, std::span<const int> labels) {
  const int k = check_labels(points, labels);
  Eigen::MatrixXd c = Eigen::MatrixXd::Zero(k, points.cols());
  std::vector<double> count(static_cast<std::size_t>(k), 0.0);
  for (Eigen::Index r = 0; r < points.rows(); ++r) {
    const int l = labels[static_cast<std::size_t>(r)];
    c.row(l) += points.row(r);
    count[static_cast<std::size_t>(l)] += 1.0;
  }
  for (int i = 0; i < k; ++i) c.row(i) /= count[static_cast<std::size_t>(i)];
  return c;
}

double davies_bouldin(const Eigen::MatrixXd& points, std::span<const int> labels) {
  const int k = check_labels(points, labels);
  if (k < 2 || static_cast<std::size_t>(k) >= labels.size()) {
    throw std::invalid_argument("davies_bouldin: " + std::to_string(k) + " clusters for " +
                                std::to_string(labels.size()) +
                                " samples; need 2 <= clusters < samples");
  }
  const Eigen::MatrixXd c = cluster_centroids(points, labels);
  std::vector<double> s(static_cast<std::size_t>(k), 0.0), count(static_cast<std::size_t>(k), 0);
  for (Eigen::Index r = 0; r < points.rows(); ++r) {
    const auto l = static_cast<std::size_t>(labels[static_cast<std::size_t>(r)]);
    s[l] += (points.row(r) - c.row(static_cast<Eigen::Index>(l))).norm();
    count[l] += 1.0;
  }
  bool all_s_zero = true, all_m_zero = true;
  for (int i = 0; i < k; ++i) {
    s[static_cast<std::size_t>(i)] /= count[static_cast<std::size_t>(i)];
    if (std::abs(s[static_cast<std::size_t>(i)]) > 1e-15) all_s_zero = false;
  }
  Eigen::MatrixXd m(k, k);
  for (int i = 0; i < k; ++i) {
    for (int j = 0; j < k; ++j) {
      m(i, j) = (c.row(i) - c.row(j)).norm();
      if (i != j && std::abs(m(i, j)) > 1e-15) all_m_zero = false;
    }
  }
  if (all_s_zero || all_m_zero) return 0.0;
  double sum = 0.0;
  for (int i = 0; i < k; ++i) {
    double worst = 0.0;
    for (int j = 0; j < k; ++j) {
      if (i == j) continue;
      const double d = m(i, j) == 0.0 ? std::numeric_limits<double>::infinity() : m(i, j);
      worst =
          std::max(worst, (s[static_cast<std::size_t>(i)] + s[static_cast<std::size_t>(j)]) / d);
    }
    sum += worst;
  }
  return sum / k;
}

std::vector<char> leave_one_out_outcomes(const Eigen::MatrixXd& points,
                                         std::span<const int> labels) {
  const int k = check_labels(points, labels);
  Eigen::MatrixXd sums = Eigen::MatrixXd::Zero(k, points.cols());
  std::vector<double> count(static_cast<std::size_t>(k), 0.0);
  for (Eigen::Index r = 0; r < points.rows(); ++r) {
    sums.row(labels[std::size_t(r)]) += points.row(r);
    count[std::size_t(labels[std::size_t(r)])] += 1;
  }
  std::vector<char> right(std::size_t(points.rows()), 0);
  for (Eigen::Index r = 0; r < points.rows(); ++r) {
    const int own = labels[std::size_t(r)];
    int best = -1;
    double best_d = std::numeric_limits<double>::infinity();
    for (int c = 0; c < k; ++c) {
      const double n = count[std::size_t(c)] - (c == own ? 1.0 : 0.0);
      if (n <= 0) continue;
      Eigen::RowVectorXd centroid = sums.row(c);
      if (c == own) centroid -= points.row(r);
      centroid /= n;
      const double d = (points.row(r) - centroid).squaredNorm();
      if (d < best_d) {
        best_d = d;
        best = c;
      }
    }
    right[std::size_t(r)] = best == own;
  }
  return right;
}

double leave_one_out_accuracy(const Eigen::MatrixXd& points, std::span<const int> labels) {
  const auto right = leave_one_out_outcomes(points, labels);
  return double(std::count(right.begin(), right.end(), 1)) / double(right.size());
}

}  // namespace kinespec::dsp
