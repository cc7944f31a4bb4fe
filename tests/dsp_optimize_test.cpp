// Nelder-Mead in a box, resampling and the frequency-domain filter bank, against analytic
// results and the single-filter path.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "dsp/offline_filter.hpp"
#include "dsp/optimize.hpp"
#include "dsp/resample.hpp"

namespace kd = kinespec::dsp;

// A smooth, non-separable bowl with its minimum at the non-integer point (2.7, 4.3): the kind of
// surface the study searches for real-valued k1, k2, started from an integer grid point.
TEST(NelderMead, FindsAKnownInteriorOptimum) {
  auto f = [](const Eigen::VectorXd& x) {
    const double a = x[0] - 2.7, b = x[1] - 4.3;
    return 1.1 + a * a + 0.5 * a * b + 2.0 * b * b + 0.1 * std::pow(a, 4);
  };
  Eigen::VectorXd x0(2), lo = Eigen::VectorXd::Zero(2), hi = Eigen::VectorXd::Constant(2, 10.0);
  x0 << 3, 4;
  const auto r = kd::minimize_nelder_mead(f, x0, lo, hi, 0.5, 1e-8, 1e-14);
  EXPECT_TRUE(r.converged);
  EXPECT_NEAR(r.x[0], 2.7, 1e-5);
  EXPECT_NEAR(r.x[1], 4.3, 1e-5);
  EXPECT_NEAR(r.value, 1.1, 1e-10);
}

// The optimum outside the box: the search ends on the boundary, at the box's best point.
TEST(NelderMead, StaysInTheBox) {
  auto f = [](const Eigen::VectorXd& x) {
    return (x[0] + 1) * (x[0] + 1) + (x[1] - 12) * (x[1] - 12);
  };
  Eigen::VectorXd x0(2), lo = Eigen::VectorXd::Zero(2), hi = Eigen::VectorXd::Constant(2, 10.0);
  x0 << 5, 5;
  const auto r = kd::minimize_nelder_mead(f, x0, lo, hi);
  EXPECT_NEAR(r.x[0], 0.0, 1e-5);
  EXPECT_NEAR(r.x[1], 10.0, 1e-5);
  EXPECT_THROW((void)kd::minimize_nelder_mead(f, x0, hi, lo), std::invalid_argument);
}

// Linear interpolation reproduces a linear ramp exactly, and downsampling a sinusoid well below
// the new Nyquist keeps it (the anti-alias filter passes it).
TEST(Resample, RampExactAndSinusoidKept) {
  std::vector<double> ramp;
  for (int n = 0; n < 61; ++n) ramp.insert(ramp.end(), {double(n), -2.0 * n});
  const auto up = kd::resample_columns(ramp, 2, 30, 120);
  ASSERT_EQ(up.size(), 2u * 241);
  for (std::size_t k = 0; k < 241; ++k) {
    EXPECT_NEAR(up[2 * k], double(k) / 4, 1e-12);
    EXPECT_NEAR(up[2 * k + 1], -double(k) / 2, 1e-12);
  }
  std::vector<double> s(1200);
  for (std::size_t n = 0; n < s.size(); ++n)
    s[n] = std::sin(2 * std::numbers::pi * 1.5 * double(n) / 120);
  const auto down = kd::resample_columns(s, 1, 120, 30);
  ASSERT_EQ(down.size(), 300u);
  for (std::size_t k = 60; k < 240; ++k)
    EXPECT_NEAR(down[k], std::sin(2 * std::numbers::pi * 1.5 * double(k) / 30), 2e-3);
}

// The study's bank (one forward FFT per channel, many gains) equals filtering by each spec alone.
TEST(FrequencyDomainBank, EqualsOneFilterAtATime) {
  const double fs = 60;
  std::vector<double> x(3 * 200);
  for (std::size_t i = 0; i < x.size(); ++i)
    x[i] = std::sin(0.05 * double(i)) + 0.3 * std::cos(0.9 * double(i % 7));
  std::vector<kd::OfflineFilterSpec> specs;
  for (auto fam :
       {kd::FilterFamily::gaussian, kd::FilterFamily::ideal, kd::FilterFamily::butterworth})
    for (double fc : {2.0, 5.0})
      specs.push_back({fam, kd::FilterApplication::frequency_domain, 4, fc, 0.5});
  const auto bank = kd::filter_frequency_domain_many(x, 3, fs, specs);
  ASSERT_EQ(bank.size(), specs.size());
  for (std::size_t k = 0; k < specs.size(); ++k) {
    const auto one = kd::OfflineFilter(specs[k], fs).apply_columns(x, 3);
    for (std::size_t i = 0; i < x.size(); ++i) ASSERT_NEAR(bank[k][i], one[i], 1e-12);
  }
  specs[0].application = kd::FilterApplication::zero_phase;
  EXPECT_THROW((void)kd::filter_frequency_domain_many(x, 3, fs, specs), std::invalid_argument);
}
