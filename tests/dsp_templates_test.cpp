// The template recogniser (dsp/templates.hpp): path resampling, DTW and the corrected score
// against an independent numpy implementation (templates.txt, gen_dsp_reference.py), cases
// worked by hand, the F1 threshold, and training that accepts a movement's new takes and
// rejects others.
#include <gtest/gtest.h>

#include <cmath>

#include "dsp/templates.hpp"
#include "reference_file.hpp"

namespace kd = kinespec::dsp;

TEST(Templates, MatchNumpy) {
  const auto ref = kinespec::test::read_reference("templates.txt");
  ASSERT_EQ(ref.size(), 20u);
  std::vector<double> scratch;
  for (std::size_t i = 0; i < ref.size(); i += 4) {
    const auto& c = ref[i];
    const std::size_t dims = std::stoul(c.words[2]);
    kd::TemplateSpec spec;
    spec.points = std::stoul(c.words[3]);
    spec.band = c.num(4);
    const auto a = ref[i + 1].nums(), b = ref[i + 2].nums(), ra = ref[i + 3].nums();
    const auto got = kd::resample_path(a, dims, spec.points);
    ASSERT_EQ(got.size(), ra.size());
    for (std::size_t k = 0; k < got.size(); ++k) EXPECT_NEAR(got[k], ra[k], 1e-10 * (1 + std::abs(ra[k])));
    const auto ca = kd::make_course(a, dims, spec), cb = kd::make_course(b, dims, spec);
    EXPECT_NEAR(kd::dtw_cost(ca, cb, dims, spec, scratch), c.num(5), 1e-9) << "case " << i / 4;
    EXPECT_NEAR(kd::course_score(ca, cb, dims, spec, scratch), c.num(6), 1e-9 * c.num(6)) << "case " << i / 4;
  }
}

TEST(Templates, PaceDoesNotCountDirectionDoes) {
  // an L-shaped path in the plane, walked evenly and then with its frames bunched at the start
  std::vector<double> even, bunched;
  for (int k = 0; k <= 20; ++k) {
    const double t = k / 20.0;
    // slow, then fast, through the corner at k = 10 as the even walk is
    const double u = k <= 10 ? 0.5 * (t * 2) * (t * 2) : 0.5 + 0.5 * std::sqrt(2 * t - 1);
    auto at = [](double s, std::vector<double>& out) {
      out.push_back(s < 0.5 ? 2 * s : 1.0);
      out.push_back(s < 0.5 ? 0.0 : 2 * (s - 0.5));
    };
    at(t, even);
    at(u, bunched);
  }
  kd::TemplateSpec spec;
  std::vector<double> scratch;
  const auto a = kd::make_course(even, 2, spec), b = kd::make_course(bunched, 2, spec);
  EXPECT_NEAR(kd::course_score(a, b, 2, spec, scratch), 0.0, 1e-9);
  EXPECT_NEAR(a.length, 2.0, 1e-12);
  // the same path walked backwards: each step is at right angles to (cost 1) or against (2)
  // every step of the other but the one over the corner, so at least ~1 a step
  std::vector<double> back;
  for (std::size_t r = even.size() / 2; r-- > 0;) back.insert(back.end(), {even[2 * r], even[2 * r + 1]});
  const auto c = kd::make_course(back, 2, spec);
  EXPECT_GT(kd::dtw_cost(a, c, 2, spec, scratch), 0.8 * double(spec.points - 1));
  // a straight line against itself reversed: exactly 2 a step along the diagonal
  const std::vector<double> line{0, 0, 1, 0, 2, 0}, enil{2, 0, 1, 0, 0, 0};
  EXPECT_NEAR(kd::dtw_cost(kd::make_course(line, 2, spec), kd::make_course(enil, 2, spec), 2, spec, scratch),
              2.0 * double(spec.points - 1), 1e-9);
  // a smaller copy of the movement in one axis: the extent's factor
  std::vector<double> squashed = even;
  for (std::size_t k = 1; k < squashed.size(); k += 2) squashed[k] *= 0.2;
  EXPECT_GT(kd::course_score(kd::make_course(squashed, 2, spec), a, 2, spec, scratch), 0.1);
  // a still course: no length, zero steps, no profile
  const std::vector<double> still(30, 0.5);
  const auto s = kd::make_course(still, 3, spec);
  EXPECT_EQ(s.length, 0.0);
  EXPECT_EQ(s.travel, std::vector<double>(3, 0.0));
}

TEST(Templates, BestF1Threshold) {
  // positives 1, 2, 3; negatives 2.5, 4, 5: F1 at 1 = 0.5, at 2 = 0.8, at 3 = 6/7 (tp 3, fp 1)
  const double t = kd::best_f1_threshold({3, 1, 2}, {5, 2.5, 4});
  EXPECT_NEAR(t, 3.5, 1e-12);  // halfway from 3 to the next score, 4
  EXPECT_TRUE(std::isinf(kd::best_f1_threshold({1}, {})));
  EXPECT_LT(kd::best_f1_threshold({}, {2, 3}), 2);
  // separated sets: the threshold lies between them
  const double u = kd::best_f1_threshold({0.1, 0.2}, {0.9, 1.0});
  EXPECT_GT(u, 0.2);
  EXPECT_LT(u, 0.9);
}

TEST(Templates, TrainedSetAcceptsNewTakesAndRejectsOthers) {
  // three movements of a point in 3-D: a circle, a figure of eight, a line there and back; two
  // examples each, the second slower and a little larger; new takes at other paces and sizes
  auto course = [](int kind, double size, double pace, int frames, double phase) {
    std::vector<double> f;
    for (int k = 0; k < frames; ++k) {
      const double t = std::pow(double(k) / (frames - 1), pace) * 2 * M_PI;
      double x = 0, y = 0, z = 0.1 * std::sin(t + phase);
      if (kind == 0) x = std::cos(t), y = std::sin(t);
      if (kind == 1) x = std::sin(t), y = std::sin(2 * t) / 2;
      if (kind == 2) x = std::sin(t / 2), y = 0.05 * std::sin(t);
      f.insert(f.end(), {size * x, size * y, size * z});
    }
    return f;
  };
  std::vector<kd::TemplateExample> ex;
  for (int kind = 0; kind < 3; ++kind) {
    ex.push_back({kind, course(kind, 1.0, 1.0, 60, 0.0), 3});
    ex.push_back({kind, course(kind, 1.2, 1.3, 90, 0.3), 3});
  }
  kd::TemplateSpec spec;
  const auto set = kd::train_templates(ex, spec);
  ASSERT_EQ(set.templates.size(), 6u);
  std::vector<double> scratch;
  for (int kind = 0; kind < 3; ++kind)
    for (double pace : {0.8, 1.15}) {
      const auto m = set.match(kd::make_course(course(kind, 0.9, pace, 75, 0.5), 3, spec), scratch);
      EXPECT_EQ(m.cls, kind) << "kind " << kind << " pace " << pace << " score " << m.score;
    }
  // a zigzag along z, never taught
  std::vector<double> zig;
  for (int k = 0; k < 60; ++k) zig.insert(zig.end(), {0.0, 0.0, double(k % 10 < 5 ? k % 10 : 10 - k % 10)});
  EXPECT_EQ(set.match(kd::make_course(zig, 3, spec), scratch).cls, -1);
  EXPECT_THROW((void)kd::train_templates({{0, {}, 3}}, spec), std::invalid_argument);
}
