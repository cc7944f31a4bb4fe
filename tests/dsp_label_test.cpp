// The label embedding's window statistics against numpy, the classifier (standardisation,
// shrinkage LDA, nearest centroid, posterior) on data with a known answer, and the label
// smoothing on synthetic label streams.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <random>
#include <vector>

#include "dsp/classifier.hpp"
#include "dsp/embedding.hpp"
#include "dsp/label_smoother.hpp"
#include "dsp/window_stats.hpp"
#include "reference_file.hpp"

namespace kd = kinespec::dsp;

// Block sums equal numpy's two-pass mean and variance over the samples the window covers (the
// block being filled and the latest complete blocks that fit) to 1e-9 relative, while the
// window fills and after, at four scales.
TEST(WindowStats, EqualsNumpy) {
  const auto ref = kinespec::test::read_reference("window_stats.txt");
  std::size_t i = 0, checked = 0;
  double worst = 0;
  while (i < ref.size()) {
    ASSERT_EQ(ref[i].tag, "series");
    const auto window = std::size_t(ref[i].num(0)), n = std::size_t(ref[i].num(1)),
               dims = std::size_t(ref[i].num(2));
    const auto x = ref[i + 1].nums();
    i += 2;
    kd::WindowStats ws(dims, window);
    std::vector<double> m(dims), v(dims);
    for (std::size_t t = 0; t < n; ++t, i += 2) {
      ws.push(std::span<const double>(x).subspan(t * dims, dims));
      const auto mean = ref[i].nums(), var = ref[i + 1].nums();
      EXPECT_LE(ws.count(), std::min(t + 1, window));
      EXPECT_GT(ws.count() + ws.block_size(), std::min(t + 1, window));
      ws.compute(m, v);
      for (std::size_t d = 0; d < dims; ++d) {
        const double em = std::abs(m[d] - mean[d]) / std::max(1.0, std::abs(mean[d]));
        const double ev = std::abs(v[d] - var[d]) / std::max(1e-6, var[d]);
        worst = std::max({worst, em, ev});
        ASSERT_LT(em, 1e-9) << "window " << window << " t " << t << " d " << d;
        ASSERT_LT(ev, 1e-9) << "window " << window << " t " << t << " d " << d;
        ++checked;
      }
    }
  }
  EXPECT_GT(checked, 2000u);
  char b[32];
  std::snprintf(b, sizeof b, "%.3g", worst);
  RecordProperty("worst_relative_error", b);
}

TEST(WindowStats, ResetAndValidation) {
  kd::WindowStats ws(2, 3);  // blocks of one sample
  const double a[] = {1, 2}, b[] = {3, 6};
  double m[2], v[2];
  ws.push(a);
  ws.push(b);
  ws.compute(m, v);
  EXPECT_DOUBLE_EQ(m[1], 4.0);
  EXPECT_DOUBLE_EQ(v[0], 1.0);
  ws.reset();
  EXPECT_EQ(ws.count(), 0u);
  ws.compute(m, v);
  EXPECT_EQ(m[0], 0.0);
  ws.push(b);
  ws.compute(m, v);
  EXPECT_DOUBLE_EQ(m[0], 3.0);
  EXPECT_EQ(v[0], 0.0);
  EXPECT_EQ(kd::WindowStats(64, 240).block_size(), 30u);  // 2 s at 120 Hz: eighths of 0.25 s
  EXPECT_THROW(kd::WindowStats(0, 3), std::invalid_argument);
  EXPECT_THROW(kd::WindowStats(2, 0), std::invalid_argument);
}

TEST(Embedding, PartsParseAndIndex) {
  const auto parts = kd::parse_embedding_parts("posture_std,features");
  ASSERT_EQ(parts.size(), 2u);
  const auto idx = kd::embedding_indices(parts);
  ASSERT_EQ(idx.size(), 50u);
  EXPECT_EQ(idx[0], 50);  // posture_std starts after q1, qc and the 48 means
  EXPECT_EQ(idx[48], 0);
  EXPECT_EQ(kd::to_string(parts), "posture_std,features");
  EXPECT_EQ(kd::part_range(kd::EmbeddingPart::joint_speed).offset + 16,
            kd::part_range(kd::EmbeddingPart::segment_dirs).offset);
  EXPECT_EQ(kd::part_range(kd::EmbeddingPart::segment_dirs).offset + 39,
            kd::part_range(kd::EmbeddingPart::travel).offset);
  // the parts lie one after the other in declaration order and fill the embedding
  for (std::size_t p = 1; p < kd::kEmbeddingParts; ++p)
    EXPECT_EQ(kd::part_range(kd::EmbeddingPart(p - 1)).offset +
                  kd::part_range(kd::EmbeddingPart(p - 1)).size,
              kd::part_range(kd::EmbeddingPart(p)).offset)
        << kd::to_string(kd::EmbeddingPart(p));
  EXPECT_EQ(kd::part_range(kd::EmbeddingPart::swing_shape).offset + 39,
            kd::part_range(kd::EmbeddingPart::travel_pace).offset);
  EXPECT_EQ(kd::part_range(kd::EmbeddingPart::tilt_swing).offset + 1, kd::kEmbeddingDims);
  EXPECT_EQ(kd::kEmbeddingDims, 238u);
  // what a pipeline samples a frame for its parts
  EXPECT_EQ(kd::PartMask::of(kd::parse_embedding_parts("features,posture_mean,joint_speed"))
                .sample_dims(),
            64u);
  EXPECT_EQ(kd::PartMask::of(kd::parse_embedding_parts("features,travel_spread")).sample_dims(),
            67u);
  EXPECT_EQ(kd::PartMask::of(kd::parse_embedding_parts("travel_pace")).sample_dims(), 67u);
  EXPECT_EQ(kd::PartMask::of(kd::parse_embedding_parts("swing_shape")).sample_dims(), 107u);
  EXPECT_EQ(kd::PartMask::of(kd::parse_embedding_parts("features,twist")).sample_dims(), 107u);
  EXPECT_EQ(kd::PartMask::of(kd::parse_embedding_parts("tilt_swing")).sample_dims(), 107u);
  EXPECT_EQ(kd::PartMask::of(kd::parse_embedding_parts("accel_shape")).sample_dims(), 123u);
  EXPECT_EQ(kd::PartMask{}.sample_dims(), kd::kPostureSampleDims);
  EXPECT_EQ(kd::parse_embedding_parts("travel,features")[0], kd::EmbeddingPart::travel);
  EXPECT_THROW((void)kd::parse_embedding_parts("features,features"), std::invalid_argument);
  try {
    (void)kd::parse_embedding_parts("posture");
    ADD_FAILURE() << "no throw";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("'posture' is not one of features, posture_mean"),
              std::string::npos)
        << e.what();
    EXPECT_NE(std::string(e.what()).find("swing_shape, travel_pace, twist, tilt_swing"),
              std::string::npos)
        << e.what();
  }
  EXPECT_THROW((void)kd::parse_embedding_parts(""), std::invalid_argument);
}

TEST(Embedding, PartWeightsParse) {
  const auto w = kd::parse_part_weights("swing_shape=0.3,travel=2");
  ASSERT_EQ(w.size(), 2u);
  EXPECT_EQ(w[0], (kd::PartWeight{kd::EmbeddingPart::swing_shape, 0.3}));
  EXPECT_EQ(w[1], (kd::PartWeight{kd::EmbeddingPart::travel, 2.0}));
  EXPECT_EQ(kd::to_string(w), "swing_shape=0.3,travel=2");
  EXPECT_EQ(kd::parse_part_weights(kd::to_string(w)), w);
  EXPECT_TRUE(kd::parse_part_weights("").empty());
  for (const char* bad : {"swing_shape", "swing_shape=", "swing_shape=0", "swing_shape=-1",
                          "swing_shape=x", "swing_shape=1e999", "swing_shape=nan",
                          "swing_shape=1,swing_shape=2", "posture=1", "swing_shape=1,"})
    EXPECT_THROW((void)kd::parse_part_weights(bad), std::invalid_argument) << bad;
}

namespace {
/// Three Gaussian categories in 6 dimensions whose means differ only along dimension 0, which
/// also carries a large nuisance shared with dimensions 2..5: nearest centroid of the
/// standardised data is fooled by the nuisance, LDA (which can subtract it) is not.
struct Synthetic {
  Eigen::MatrixXd x;
  std::vector<int> labels, groups;
};
Synthetic synthetic(unsigned seed, int per_clip) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> n01;
  Synthetic s;
  const int clips = 4;
  s.x.resize(3 * clips * per_clip, 6);
  int r = 0;
  for (int c = 0; c < 3; ++c)
    for (int g = 0; g < clips; ++g)
      for (int k = 0; k < per_clip; ++k, ++r) {
        const double common = n01(rng);
        s.x(r, 0) = 1.0 * c + 2.0 * common + 0.1 * n01(rng);
        s.x(r, 1) = 20.0 * n01(rng);
        for (int d = 2; d < 6; ++d) s.x(r, d) = 2.0 * common + 0.1 * n01(rng);
        s.labels.push_back(c);
        s.groups.push_back(c * clips + g);
      }
  return s;
}
}  // namespace

TEST(EmbeddingClassifier, LdaWhitensAndClassifies) {
  const auto train = synthetic(1, 200), test = synthetic(2, 100);
  const std::vector<std::string> names = {"a", "b", "c"};
  const kd::ClassifierSpec spec{{0, 1, 2, 3, 4, 5}, true, 0.0};
  const auto m = kd::EmbeddingClassifier::train(train.x, train.labels, train.groups, names, spec);
  EXPECT_EQ(m.dims(), 2u);  // C - 1 discriminants
  // w^T S_w w = I: the within-category scatter of the projected training data is white.
  Eigen::MatrixXd z =
      (train.x.rowwise() - m.mean.transpose()).array().rowwise() / m.scale.transpose().array();
  Eigen::MatrixXd y = z * m.projection;
  for (Eigen::Index r = 0; r < y.rows(); ++r)
    y.row(r) -= m.centroids.row(train.labels[std::size_t(r)]);
  const Eigen::MatrixXd cov = y.transpose() * y / double(y.rows());
  EXPECT_LT((cov - Eigen::MatrixXd::Identity(2, 2)).cwiseAbs().maxCoeff(), 1e-9);
  EXPECT_NEAR(m.within_var, 1.0, 1e-9);

  auto accuracy = [&](const kd::EmbeddingClassifier& k) {
    auto s = k.make_scratch();
    std::vector<double> d(3), p(3);
    int right = 0;
    for (Eigen::Index r = 0; r < test.x.rows(); ++r) {
      const Eigen::VectorXd row = test.x.row(r).transpose();
      const int c = k.classify(std::span<const double>(row.data(), 6), s, d);
      k.posterior(d, p);
      EXPECT_NEAR(p[0] + p[1] + p[2], 1.0, 1e-12);
      EXPECT_EQ(std::max_element(p.begin(), p.end()) - p.begin(), c);
      right += c == test.labels[std::size_t(r)];
    }
    return double(right) / double(test.x.rows());
  };
  const double lda = accuracy(m);
  const auto nc = kd::EmbeddingClassifier::train(train.x, train.labels, train.groups, names,
                                                 {{0, 1, 2, 3, 4, 5}, false, 0.0});
  const double centroid = accuracy(nc);
  EXPECT_GT(lda, 0.98);       // x0 - mean(x2..x5): noise ~0.11 on a spacing of 1
  EXPECT_LT(centroid, 0.90);  // the standardised nuisance dimension swamps the signal
  RecordProperty("lda_accuracy", std::to_string(lda));
  RecordProperty("centroid_accuracy", std::to_string(centroid));

  // A non-finite used value gives no category and infinite distances.
  std::vector<double> e(6, 0.0), d(3);
  e[3] = NAN;
  auto s = m.make_scratch();
  EXPECT_EQ(m.classify(e, s, d), -1);
  EXPECT_TRUE(std::isinf(d[0]));
  // ... and so does a scratch that is not this classifier's (no resizing in a noexcept call)
  e[3] = 0;
  EXPECT_GE(m.classify(e, s, d), 0);
  kd::EmbeddingClassifier::Scratch empty;
  EXPECT_EQ(m.classify(e, empty, d), -1);
  EXPECT_TRUE(std::isinf(d[1]));
  // Centroids are means of clip means: one long clip does not outweigh three short ones.
  EXPECT_THROW(
      (void)kd::EmbeddingClassifier::train(train.x, train.labels, train.groups, {"a"}, spec),
      std::invalid_argument);
}

// A weight divides a dimension's scale: without LDA the standardised space, its centroids and
// distances scale with it (worked from the unweighted model); with LDA and no shrinkage nothing
// changes (the projection whitens the within-category scatter whatever the scales); with
// shrinkage the weights move the identity's share and so the labels.
TEST(EmbeddingClassifier, WeightsScaleTheStandardisedSpace) {
  const auto train = synthetic(1, 50), test = synthetic(2, 20);
  const std::vector<std::string> names = {"a", "b", "c"};
  const std::vector<double> w = {1.0, 0.01, 0.5, 0.5, 2.0, 2.0};
  kd::ClassifierSpec plain{{0, 1, 2, 3, 4, 5}, false, 0.0}, weighted = plain;
  weighted.weights = w;
  const auto m1 = kd::EmbeddingClassifier::train(train.x, train.labels, train.groups, names, plain);
  const auto mw =
      kd::EmbeddingClassifier::train(train.x, train.labels, train.groups, names, weighted);
  std::vector<double> d(3);
  auto s = mw.make_scratch();
  for (Eigen::Index j = 0; j < 6; ++j) {
    EXPECT_NEAR(mw.scale[j], m1.scale[j] / w[std::size_t(j)], 1e-12 * m1.scale[j]);
    for (Eigen::Index c = 0; c < 3; ++c)
      EXPECT_NEAR(mw.centroids(c, j), m1.centroids(c, j) * w[std::size_t(j)], 1e-9);
  }
  for (Eigen::Index r = 0; r < test.x.rows(); ++r) {
    const Eigen::VectorXd row = test.x.row(r).transpose();
    (void)mw.classify(std::span<const double>(row.data(), 6), s, d);
    for (Eigen::Index c = 0; c < 3; ++c) {
      double d2 = 0;
      for (Eigen::Index j = 0; j < 6; ++j) {
        const double z = (row[j] - m1.mean[j]) / m1.scale[j] * w[std::size_t(j)];
        d2 += std::pow(z - m1.centroids(c, j) * w[std::size_t(j)], 2);
      }
      EXPECT_NEAR(d[std::size_t(c)], std::sqrt(d2), 1e-9);
    }
  }
  // LDA without shrinkage: the same labels and distances; with shrinkage: other distances
  auto labels_of = [&](double shrinkage, const std::vector<double>& weights) {
    kd::ClassifierSpec spec{{0, 1, 2, 3, 4, 5}, true, shrinkage};
    spec.weights = weights;
    const auto m = kd::EmbeddingClassifier::train(train.x, train.labels, train.groups, names, spec);
    auto sc = m.make_scratch();
    std::vector<double> all;
    for (Eigen::Index r = 0; r < test.x.rows(); ++r) {
      const Eigen::VectorXd row = test.x.row(r).transpose();
      (void)m.classify(std::span<const double>(row.data(), 6), sc, d);
      all.insert(all.end(), d.begin(), d.end());
    }
    return all;
  };
  const auto a = labels_of(0.0, {}), b = labels_of(0.0, w);
  for (std::size_t i = 0; i < a.size(); ++i) EXPECT_NEAR(a[i], b[i], 1e-6 * (1 + a[i]));
  const auto c = labels_of(0.5, {}), e = labels_of(0.5, w);
  double most = 0;
  for (std::size_t i = 0; i < c.size(); ++i) most = std::max(most, std::abs(c[i] - e[i]));
  EXPECT_GT(most, 0.01);
  for (const std::vector<double>& bad : std::vector<std::vector<double>>{
           {1, 1, 1}, {1, 1, 1, 1, 1, 0}, {1, 1, 1, 1, 1, -1}, {1, 1, 1, 1, 1, NAN}}) {
    weighted.weights = bad;
    EXPECT_THROW(
        (void)kd::EmbeddingClassifier::train(train.x, train.labels, train.groups, names, weighted),
        std::invalid_argument);
  }
}

TEST(EmbeddingClassifier, CentroidIsMeanOfClipMeans) {
  // category 0: one clip of 1 window at 0 and one clip of 9 windows at 10 -> centroid 5
  Eigen::MatrixXd x(11, 1);
  std::vector<int> labels, groups;
  x(0, 0) = 0;
  labels.push_back(0), groups.push_back(0);
  for (int k = 0; k < 9; ++k) x(1 + k, 0) = 10, labels.push_back(0), groups.push_back(1);
  x(10, 0) = 100;
  labels.push_back(1), groups.push_back(2);
  const auto m = kd::EmbeddingClassifier::train(x, labels, groups, {"a", "b"}, {{0}, false, 0});
  const double c0 = m.centroids(0, 0) * m.scale[0] + m.mean[0];
  EXPECT_NEAR(c0, 5.0, 1e-12);
  EXPECT_EQ(m.counts[0], 10u);
}

// The held-out radius, worked by hand on one dimension without LDA (standardised space: the
// training mean and RMS are taken out first). Category a: clips at 0, 2, 4, 6, 8, 10 (two
// windows each, at c - 0.5 and c + 0.5); category b: one clip. a's six clips are dealt to the 5
// folds in turn (the clip at 10 shares fold 0 with the one at 0); each held-out window is
// measured against the mean of the clip means of a outside its fold. b has one clip: none of
// its windows is measured. Calibrating leaves the model itself as it was.
TEST(EmbeddingClassifier, HeldOutRadiusWorkedByHand) {
  Eigen::MatrixXd x(14, 1);
  std::vector<int> labels, groups;
  for (int g = 0; g < 6; ++g)
    for (double d : {-0.5, 0.5}) {
      x(Eigen::Index(labels.size()), 0) = 2.0 * g + d;
      labels.push_back(0);
      groups.push_back(g);
    }
  x(12, 0) = 40, x(13, 0) = 41;
  labels.insert(labels.end(), {1, 1});
  groups.insert(groups.end(), {6, 6});
  kd::ClassifierSpec spec{{0}, false, 0, 0.2};
  const auto m = kd::EmbeddingClassifier::train(x, labels, groups, {"a", "b"}, spec);
  const double scale = m.scale[0];
  // by hand, in data units: fold 0 holds clips 0 and 10 (training mean of clips 2..8 = 5),
  // fold f = 1..4 holds clip 2f (mean of the other five clip centres)
  std::vector<double> d;
  for (double w : {-0.5, 0.5, 9.5, 10.5}) d.push_back(std::abs(w - 5.0));
  for (int f = 1; f <= 4; ++f) {
    const double others = (30.0 - 2.0 * f) / 5.0;
    for (double w : {2.0 * f - 0.5, 2.0 * f + 0.5}) d.push_back(std::abs(w - others));
  }
  ASSERT_EQ(d.size(), 12u);
  std::sort(d.begin(), d.end());
  // the smallest distance that 1 - 0.2 of the 12 lie within: the ceil(9.6) = 10th
  EXPECT_NEAR(m.held_out_radius * scale, d[9], 1e-9);
  EXPECT_EQ(m.held_out_windows, 12u);
  spec.false_unknown = 0;
  const auto plain = kd::EmbeddingClassifier::train(x, labels, groups, {"a", "b"}, spec);
  EXPECT_EQ(plain.held_out_radius, 0.0);
  EXPECT_EQ(plain.centroids, m.centroids);
  EXPECT_EQ(plain.spreads, m.spreads);
  // LDA too: calibrating changes nothing of the model but the radius
  Eigen::MatrixXd x2(14, 2);
  x2.col(0) = x.col(0);
  for (Eigen::Index r = 0; r < 14; ++r) x2(r, 1) = std::sin(double(r));
  const auto l0 =
      kd::EmbeddingClassifier::train(x2, labels, groups, {"a", "b"}, {{0, 1}, true, 0.1, 0});
  const auto l1 =
      kd::EmbeddingClassifier::train(x2, labels, groups, {"a", "b"}, {{0, 1}, true, 0.1, 0.05});
  EXPECT_EQ(l0.projection, l1.projection);
  EXPECT_EQ(l0.centroids, l1.centroids);
  EXPECT_GT(l1.held_out_radius, 0.0);
  spec.false_unknown = 1.0;
  EXPECT_THROW((void)kd::EmbeddingClassifier::train(x, labels, groups, {"a", "b"}, spec),
               std::invalid_argument);
  // One clip a category (a room shows each movement once): every clip falls in fold 0, so no
  // fold leaves anything to fit. No radius is measured (the spread rule holds), and nothing is
  // fitted to no rows (that divided by zero in Eigen: SIGFPE, the node's training thread too).
  const std::vector<int> one_each = {0, 0, 1, 1}, clip_each = {0, 0, 1, 1};
  Eigen::MatrixXd x4(4, 2);
  x4 << 0, 1, 0.5, 1.2, 5, -1, 5.5, -0.7;
  for (const bool lda : {false, true}) {
    const auto m1 = kd::EmbeddingClassifier::train(x4, one_each, clip_each, {"a", "b"},
                                                   {{0, 1}, lda, 0.1, 0.05});
    EXPECT_EQ(m1.held_out_windows, 0u);
    EXPECT_EQ(m1.held_out_radius, 0.0);
  }
}

// Copies of a take (another format, a tempo copy: each its own clip) are held out together:
// the hand-worked set above with every clip of a copied 0.25 higher, the copy its own group of
// the same take. Each fold measures a take's four windows against the mean of the other takes'
// eight clip means. Dealt clip by clip instead, a copy in the training fold calibrates its own
// take: another radius (on CMU with its second formats: 2.8% of held-out windows unknown
// instead of 1.1%).
TEST(EmbeddingClassifier, CopiesOfATakeCalibrateTogether) {
  Eigen::MatrixXd x(26, 1);
  std::vector<int> labels, groups, takes;
  for (int g = 0; g < 6; ++g)
    for (const double copy : {0.0, 0.25})
      for (const double d : {-0.5, 0.5}) {
        x(Eigen::Index(labels.size()), 0) = 2.0 * g + copy + d;
        labels.push_back(0);
        groups.push_back(2 * g + (copy > 0));
        takes.push_back(g);
      }
  x(24, 0) = 40, x(25, 0) = 41;
  labels.insert(labels.end(), {1, 1});
  groups.insert(groups.end(), {12, 12});
  takes.insert(takes.end(), {6, 6});
  const kd::ClassifierSpec spec{{0}, false, 0, 0.2};
  const auto m = kd::EmbeddingClassifier::train(x, labels, groups, {"a", "b"}, spec, takes);
  std::vector<double> d;
  for (double w : {-0.5, 0.5, -0.25, 0.75, 9.5, 10.5, 9.75, 10.75})
    d.push_back(std::abs(w - 5.125));  // fold 0: takes 0 and 5 out, takes 1..4 in
  for (int f = 1; f <= 4; ++f) {
    const double others = (30.0 - 2.0 * f) / 5.0 + 0.125;
    for (double w : {-0.5, 0.5, -0.25, 0.75}) d.push_back(std::abs(2.0 * f + w - others));
  }
  std::sort(d.begin(), d.end());
  EXPECT_EQ(m.held_out_windows, 24u);
  EXPECT_NEAR(m.held_out_radius * m.scale[0], d[19], 1e-9);  // ceil(0.8 x 24) = the 20th
  const auto leaky = kd::EmbeddingClassifier::train(x, labels, groups, {"a", "b"}, spec);
  EXPECT_GT(std::abs(leaky.held_out_radius - m.held_out_radius), 1e-3);
  EXPECT_EQ(leaky.centroids, m.centroids);  // only the radius depends on the takes
  EXPECT_THROW((void)kd::EmbeddingClassifier::train(x, labels, groups, {"a", "b"}, spec,
                                                    std::span<const int>(takes).first(3)),
               std::invalid_argument);
}

// A clean switch: one-hot evidence for class 0 for 5 s, then class 1. The smoothed label
// changes exactly once, tau ln(2 / (1 - lead)) + hold after the switch (to one update).
TEST(LabelSmoother, FollowsACleanSwitchWithinTheDocumentedDelay) {
  const double dt = 1.0 / 120;
  kd::SmoothingSpec spec;  // defaults: tau 1 s, lead 0.2, hold 0.3 s
  kd::LabelSmoother sm(3, spec, dt);
  const double a[] = {1, 0, 0}, b[] = {0, 1, 0};
  int changes = 0, last = -1;
  double switched_at = -1;
  for (int k = 0; k < 120 * 10; ++k) {
    const double t = k * dt;
    const int l = sm.push(t < 5 ? std::span<const double>(a) : std::span<const double>(b));
    if (last >= 0 && l != last) {
      ++changes;
      switched_at = t - 5;
    }
    last = l;
  }
  EXPECT_EQ(changes, 1);
  EXPECT_EQ(last, 1);
  EXPECT_NEAR(spec.switch_delay_s(), std::log(2.5) + 0.3, 1e-12);
  EXPECT_NEAR(switched_at, spec.switch_delay_s(), 1.5 * dt);
  RecordProperty("switch_delay_s", std::to_string(switched_at));
}

// Flicker: a per-window label that is right 70% of the time and otherwise one of two wrong
// classes at random must not flicker the published label.
TEST(LabelSmoother, DoesNotFlickerOnNoisyWindows) {
  const double dt = 1.0 / 120;
  kd::LabelSmoother sm(3, {}, dt);
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(0, 1);
  int changes = 0, last = -1, right = 0;
  const int n = 120 * 60;
  for (int k = 0; k < n; ++k) {
    double p[3] = {0, 0, 0};
    const double r = u(rng);
    p[r < 0.7 ? 0 : (r < 0.85 ? 1 : 2)] = 1;
    const int l = sm.push(p);
    if (last >= 0 && l != last) ++changes;
    last = l;
    right += l == 0;
  }
  EXPECT_EQ(changes, 0);
  EXPECT_EQ(right, n - 0);
  // and without smoothing the same stream changes label about every other window
  kd::SmoothingSpec none;
  none.time_constant_s = 0;
  none.lead = 0;
  none.hold_s = 0;
  kd::LabelSmoother raw(3, none, dt);
  std::mt19937 rng2(7);
  changes = 0;
  last = -1;
  for (int k = 0; k < n; ++k) {
    double p[3] = {0, 0, 0};
    const double r = std::uniform_real_distribution<double>(0, 1)(rng2);
    p[r < 0.7 ? 0 : (r < 0.85 ? 1 : 2)] = 1;
    const int l = raw.push(p);
    if (last >= 0 && l != last) ++changes;
    last = l;
  }
  EXPECT_GT(changes, n / 3);
}

// The windows since a reset weigh as the exponential average weighs them, the first no more
// than the rest: the evidence is the weighted mean sum a (1 - a)^(n - i) p_i / sum a (1 - a)^(n -
// i), summed here directly, and a wrong first window gives way within a few windows and hold_s,
// not after tau ln(2 / (1 - lead)) + hold_s as a switch long after the reset does.
TEST(LabelSmoother, TheFirstWindowWeighsAsOneWindow) {
  const double dt = 1.0 / 30;
  kd::SmoothingSpec spec;  // tau 1 s, lead 0.2, hold 0.3 s
  kd::LabelSmoother sm(3, spec, dt);
  const double alpha = 1 - std::exp(-dt / spec.time_constant_s);
  std::vector<std::array<double, 3>> seen;
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(0, 1);
  int switched = -1;
  for (int n = 0; n < 90; ++n) {
    std::array<double, 3> p{};
    if (n == 0) {
      p = {0.8, 0.1, 0.1};  // a wrong first window
    } else {
      const double r = u(rng);  // then class 1, noisily
      p = {0.3 * r, 0.6 + 0.1 * r, 0.4 - 0.4 * r};
    }
    seen.push_back(p);
    const int l = sm.push(p);
    if (n == 0) {
      EXPECT_EQ(l, 0);
    }
    if (switched < 0 && l == 1) switched = n;
    std::array<double, 3> ref{};
    double wsum = 0;
    for (std::size_t i = 0; i < seen.size(); ++i) {
      const double w = alpha * std::pow(1 - alpha, double(seen.size() - 1 - i));
      wsum += w;
      for (std::size_t c = 0; c < 3; ++c) ref[c] += w * seen[i][c];
    }
    for (std::size_t c = 0; c < 3; ++c) EXPECT_NEAR(sm.evidence()[c], ref[c] / wsum, 1e-12) << n;
  }
  // the lead is reached within a few windows of class 1, then the hold (9 updates, 0.3 s)
  const int hold = int(std::ceil(spec.hold_s / dt - 1e-9));
  EXPECT_GE(switched, hold);
  EXPECT_LE(switched, hold + 4);
  EXPECT_LT(switched * dt, spec.switch_delay_s() / 2);
  RecordProperty("switched_after_windows", std::to_string(switched));
}

// A window that holds the one before (still filling) replaces the evidence: 20 nested windows of
// class 0 weigh nothing once a nested window of class 1 arrives (the evidence is its p, to 4 ulp),
// and the label follows after the hold alone; the hysteresis still stands (a nested window that
// leads by less than `lead` changes nothing). Once the windows slide, they are averaged again,
// the last nested one counting as the first window after a reset.
TEST(LabelSmoother, AFillingWindowReplacesTheEvidence) {
  const double dt = 1.0 / 30;
  kd::SmoothingSpec spec;  // tau 1 s, lead 0.2, hold 0.3 s
  kd::LabelSmoother sm(3, spec, dt);
  const std::array<double, 3> a{0.9, 0.05, 0.05}, close{0.45, 0.5, 0.05}, b{0.1, 0.85, 0.05};
  for (int n = 0; n < 20; ++n) EXPECT_EQ(sm.push(a, n > 0), 0);
  for (int n = 0; n < 12; ++n) {
    EXPECT_EQ(sm.push(close, true), 0) << n;  // 0.05 ahead, less than the lead
    for (std::size_t c = 0; c < 3; ++c) EXPECT_DOUBLE_EQ(sm.evidence()[c], close[c]);
  }
  const int hold = int(std::ceil(spec.hold_s / dt - 1e-9));
  int switched = -1;
  for (int n = 0; n < 20 && switched < 0; ++n) {
    if (sm.push(b, true) == 1) switched = n;
    for (std::size_t c = 0; c < 3; ++c) EXPECT_DOUBLE_EQ(sm.evidence()[c], b[c]);
  }
  EXPECT_EQ(switched, hold);  // the first window leads, the next `hold` hold it
  // sliding windows join the average: a (the first after the nested b) weighs 1 - a of it
  const double alpha = 1 - std::exp(-dt / spec.time_constant_s);
  sm.push(a);
  const double w_last = alpha / (alpha + alpha * (1 - alpha));
  for (std::size_t c = 0; c < 3; ++c)
    EXPECT_NEAR(sm.evidence()[c], b[c] + w_last * (a[c] - b[c]), 1e-15);
  EXPECT_EQ(sm.label(), 1);
}

TEST(LabelSmoother, ResetStartsFromTheNextWindowAndValidates) {
  kd::LabelSmoother sm(2, {}, 0.01);
  const double a[] = {0.9, 0.1}, b[] = {0.2, 0.8};
  EXPECT_EQ(sm.push(a), 0);
  EXPECT_EQ(sm.runner_up(), 1);
  EXPECT_EQ(sm.push(b), 0);  // one window is not enough
  sm.reset();
  EXPECT_EQ(sm.label(), -1);
  EXPECT_EQ(sm.push(b), 1);  // after a reset the first window decides
  EXPECT_THROW(kd::LabelSmoother(0, {}, 0.01), std::invalid_argument);
  EXPECT_THROW(kd::LabelSmoother(2, {}, 0), std::invalid_argument);
  kd::SmoothingSpec bad;
  bad.lead = 1;
  EXPECT_THROW(bad.validate(), std::invalid_argument);
}

// Every clip counts once however many windows it has: the centroid is the mean of the clips'
// means, not of their windows. Worked by hand; only the rows given count.
TEST(EmbeddingClassifier, MeanOfGroupMeansWorkedByHand) {
  Eigen::MatrixXd z(6, 2);
  z << 0, 0,     //  group 0 (label 0): one row, mean (0, 0)
      4, 2,      //  group 1 (label 0): three rows, mean (5, 3)
      5, 3,      //
      6, 4,      //
      9, 9,      //  group 2 (label 1)
      100, 100;  // group 2 too, but not among the rows
  const std::vector<int> labels = {0, 0, 0, 0, 1, 1}, groups = {0, 1, 1, 1, 2, 2};
  const std::vector<Eigen::Index> rows = {0, 1, 2, 3, 4};
  const auto m = kd::mean_of_group_means(z, labels, groups, rows, 3);
  EXPECT_DOUBLE_EQ(m.centroids(0, 0), 2.5);  // (0 + 5) / 2, not (0 + 15) / 4
  EXPECT_DOUBLE_EQ(m.centroids(0, 1), 1.5);
  EXPECT_DOUBLE_EQ(m.centroids(1, 0), 9.0);
  EXPECT_EQ(m.groups[0], 2.0);
  EXPECT_EQ(m.groups[1], 1.0);
  EXPECT_EQ(m.groups[2], 0.0);  // no rows: a zero row
  EXPECT_EQ(m.centroids.row(2).norm(), 0.0);
}
