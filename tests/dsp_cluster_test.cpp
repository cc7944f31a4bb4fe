// Davies-Bouldin index against scikit-learn's davies_bouldin_score (davies_bouldin.txt) and the
// nearest-centroid classifier on cases worked by hand.
#include <gtest/gtest.h>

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

TEST(NearestCentroid, TrainsAndClassifies) {
  Eigen::MatrixXd x(6, 2);
  x << 0, 0, 2, 0, 1, 3,       // category a: centroid (1, 1)
      10, 10, 12, 10, 11, 13;  // category b: centroid (11, 11)
  std::vector<int> l{0, 0, 0, 1, 1, 1};
  const auto model = kd::NearestCentroid::train(x, l, {"a", "b"});
  ASSERT_EQ(model.categories().size(), 2u);
  EXPECT_NEAR(model.categories()[0].centroid.x(), 1.0, 1e-15);
  EXPECT_NEAR(model.categories()[1].centroid.y(), 11.0, 1e-15);
  // spread = sqrt(mean squared distance) = sqrt((2 + 2 + 4) / 3)
  EXPECT_NEAR(model.categories()[0].spread, std::sqrt(8.0 / 3.0), 1e-14);
  const auto c = model.classify(Eigen::Vector2d(4, 4));
  EXPECT_EQ(c.index, 0);
  ASSERT_EQ(c.distances.size(), 2u);
  EXPECT_NEAR(c.distances[0], std::sqrt(18.0), 1e-14);
  EXPECT_NEAR(c.distances[1], std::sqrt(98.0), 1e-14);
  EXPECT_EQ(model.classify(Eigen::Vector2d(8, 9)).index, 1);
  EXPECT_EQ(model.classify(Eigen::Vector2d(NAN, 0)).index, -1);
  EXPECT_THROW((void)kd::NearestCentroid::train(x, l, {"a"}), std::invalid_argument);
}
