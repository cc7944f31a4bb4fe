// Davies-Bouldin index against scikit-learn's davies_bouldin_score (davies_bouldin.txt), the
// leave-one-out nearest-centroid rule on a case worked by hand, and the stratified bootstrap
// against numpy's quantiles and the normal approximation.
#include <gtest/gtest.h>

#include <cmath>

#include "dsp/bootstrap.hpp"
#include "dsp/cluster.hpp"
#include "reference_file.hpp"

namespace kd = kinespec::dsp;

TEST(DaviesBouldin, MatchesScikitLearn) {
  const auto ref = kinespec::test::read_reference("davies_bouldin.txt");
  ASSERT_EQ(ref.size(), 15u);
  for (std::size_t i = 0; i < ref.size(); i += 3) {
    const int dim = std::stoi(ref[i].words[1]);
    const int n = std::stoi(ref[i].words[2]);
    const auto flat = ref[i + 1].nums();
    Eigen::MatrixXd x(n, dim);
    for (int r = 0; r < n; ++r)
      for (int c = 0; c < dim; ++c) x(r, c) = flat[std::size_t(r * dim + c)];
    std::vector<int> labels;
    for (const auto& w : ref[i + 2].words) labels.push_back(std::stoi(w));
    const double expect = ref[i].num(3);
    EXPECT_NEAR(kd::davies_bouldin(x, labels), expect, 1e-12 * expect) << "case " << i / 3;
  }
}

TEST(DaviesBouldin, DegenerateAndBadInput) {
  Eigen::MatrixXd x(4, 2);
  x << 0, 0, 0, 0, 1, 1, 1, 1;  // every point on its centroid: s_i = 0 -> 0 (scikit-learn too)
  std::vector<int> l{0, 0, 1, 1};
  EXPECT_EQ(kd::davies_bouldin(x, l), 0.0);
  EXPECT_THROW((void)kd::davies_bouldin(x, std::vector<int>{0, 0, 0, 0}), std::invalid_argument);
  EXPECT_THROW((void)kd::davies_bouldin(x, std::vector<int>{0, 1, 2, 3}), std::invalid_argument);
  EXPECT_THROW((void)kd::davies_bouldin(x, std::vector<int>{0, 0, 2, 2}), std::invalid_argument);
  EXPECT_THROW((void)kd::davies_bouldin(x, std::vector<int>{0, 1}), std::invalid_argument);
  x(0, 0) = NAN;
  EXPECT_THROW((void)kd::davies_bouldin(x, l), std::invalid_argument);
}

TEST(LeaveOneOut, OutcomesPerPointWorkedByHand) {
  // a: (0,0) (2,0) (1,3) (8,9); b: (10,10) (12,10). Without (8,9) a's centroid is (1, 1) and
  // b's (11, 10): distance^2 113 against 10, so it goes to b; every other point stays (scikit-
  // learn's NearestCentroid under LeaveOneOut gives the same outcomes).
  Eigen::MatrixXd x(6, 2);
  x << 0, 0, 2, 0, 1, 3, 8, 9, 10, 10, 12, 10;
  const std::vector<int> l{0, 0, 0, 0, 1, 1};
  const auto right = kd::leave_one_out_outcomes(x, l);
  EXPECT_EQ(right, (std::vector<char>{1, 1, 1, 0, 1, 1}));
  EXPECT_DOUBLE_EQ(kd::leave_one_out_accuracy(x, l), 5.0 / 6.0);
}

TEST(Bootstrap, QuantilesAsNumpy) {
  const std::vector<double> v{1, 2, 3, 4};
  EXPECT_DOUBLE_EQ(kd::quantile_sorted(v, 0.25), 1.75);  // numpy.quantile, linear
  EXPECT_DOUBLE_EQ(kd::quantile_sorted(v, 0.975), 3.925);
  EXPECT_DOUBLE_EQ(kd::quantile_sorted(v, 1.0), 4.0);
  EXPECT_DOUBLE_EQ(kd::quantile_sorted(std::vector<double>{5.0}, 0.3), 5.0);
}

TEST(Bootstrap, MeanOfOutcomesMatchesTheNormalApproximation) {
  // 400 outcomes, half right: the mean's bootstrap distribution is ~ N(0.5, 0.025^2), so the
  // 95% interval is 0.5 -+ 1.96 * 0.025 = [0.451, 0.549] (Monte-Carlo error of the quantiles at
  // 4000 resamples ~0.002; tolerance 0.006).
  std::vector<int> labels(400, 0);
  std::vector<double> y(400);
  for (std::size_t i = 0; i < y.size(); ++i) y[i] = double(i % 2);
  auto mean = [&](std::span<const std::size_t> rows) {
    double s = 0;
    for (std::size_t r : rows) s += y[r];
    return s / double(rows.size());
  };
  const auto ci = kd::stratified_bootstrap(labels, mean, 4000, 0.95, 7);
  const double half = 1.959964 * std::sqrt(0.25 / 400);
  EXPECT_NEAR(ci.lo, 0.5 - half, 0.006);
  EXPECT_NEAR(ci.hi, 0.5 + half, 0.006);
  const auto again = kd::stratified_bootstrap(labels, mean, 4000, 0.95, 7);
  EXPECT_EQ(ci.lo, again.lo);  // deterministic for a seed
  EXPECT_EQ(ci.hi, again.hi);
}

TEST(Bootstrap, ResamplesWithinEachLabel) {
  // label 0 all wrong, label 1 all right, 100 each: stratified, every resample has 100 of each,
  // so the mean is exactly 0.5 every time (a plain bootstrap would spread around it).
  std::vector<int> labels(200);
  for (std::size_t i = 100; i < 200; ++i) labels[i] = 1;
  auto mean = [&](std::span<const std::size_t> rows) {
    double s = 0;
    for (std::size_t r : rows) s += labels[r];
    return s / double(rows.size());
  };
  const auto ci = kd::stratified_bootstrap(labels, mean, 500);
  EXPECT_EQ(ci.lo, 0.5);
  EXPECT_EQ(ci.hi, 0.5);
  const auto none = kd::stratified_bootstrap(
      labels, [](auto) { return NAN; }, 10);
  EXPECT_TRUE(std::isnan(none.lo) && std::isnan(none.hi));
  EXPECT_THROW((void)kd::stratified_bootstrap(labels, mean, 0), std::invalid_argument);
  EXPECT_THROW((void)kd::stratified_bootstrap(labels, mean, 10, 1.0), std::invalid_argument);
  EXPECT_THROW((void)kd::stratified_bootstrap(std::vector<int>{-1}, mean, 10),
               std::invalid_argument);
}
