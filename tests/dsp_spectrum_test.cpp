// PSD, q1 and qc against an independent numpy implementation of METHOD.md sections 4-5
// (tests/reference/gen_dsp_reference.py, spectrum.txt), plus Parseval and a sinusoid's bin.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <numeric>

#include "dsp/motion.hpp"
#include "dsp/spectrum.hpp"
#include "reference_file.hpp"

namespace kd = kinespec::dsp;

TEST(Spectrum, ZeroPadLength) {
  EXPECT_EQ(kd::zero_pad_length(2), 2048u);
  EXPECT_EQ(kd::zero_pad_length(2048), 2048u);
  EXPECT_EQ(kd::zero_pad_length(2049), 4096u);
  EXPECT_EQ(kd::zero_pad_length(5000), 8192u);
}

// P(m) to 1e-12 of its peak, q1 and qc to 1e-9 relative, for 5 series (N_ZP 2048 and 4096,
// N = 2048 and 2049 on the padding boundary) and 7 weight pairs including real-valued ones.
TEST(Spectrum, MatchesNumpyReference) {
  const auto ref = kinespec::test::read_reference("spectrum.txt");
  std::size_t i = 0, cases = 0;
  while (i < ref.size()) {
    ASSERT_EQ(ref[i].tag, "spectrum");
    const double rate = ref[i].num(0);
    const std::size_t n_zp = std::stoul(ref[i].words[2]);
    const double df = ref[i].num(3);
    const auto v = ref[i + 1].nums();
    const auto P = ref[i + 2].nums();
    i += 3;
    kd::SpectrumAnalyzer an(v.size(), 1.0 / rate);
    const auto mine = an.psd(v);
    EXPECT_EQ(an.n_zp(), n_zp);
    EXPECT_NEAR(an.df_hz(), df, 1e-15);
    ASSERT_EQ(mine.size(), P.size());
    const double peak = *std::max_element(P.begin(), P.end());
    for (std::size_t m = 0; m < P.size(); ++m) ASSERT_NEAR(mine[m], P[m], 1e-12 * peak) << m;
    for (; i < ref.size() && ref[i].tag == "features"; ++i) {
      const kd::FeatureWeights w{ref[i].num(0), ref[i].num(1)};
      kd::SpectrumAnalyzer wa(v.size(), 1.0 / rate, w);
      const kd::Features f = wa.features(v);
      EXPECT_NEAR(f.q1, ref[i].num(2), 1e-9 * std::abs(ref[i].num(2))) << w.k1;
      EXPECT_NEAR(f.qc, ref[i].num(3), 1e-9 * std::abs(ref[i].num(3))) << w.k2;
      // The free functions the study uses give the same numbers.
      const std::vector<double> Pv(mine.begin(), mine.end());
      EXPECT_NEAR(kd::weighted_log_integral(Pv, df, w.k1), f.q1, 1e-12 * std::abs(f.q1) + 1e-12);
      EXPECT_NEAR(kd::weighted_log_integral(kd::curvature_density(Pv, df), df, w.k2), f.qc,
                  1e-12 * std::abs(f.qc) + 1e-12);
    }
    ++cases;
  }
  EXPECT_EQ(cases, 5u);
}

// Parseval for the Heinzel normalisation: sum P(m) df = sum (v w)^2 / S2 over the one-sided
// spectrum (bins 0 and N_ZP/2 counted once), since sum |V|^2 = N_ZP sum (v w)^2.
TEST(Spectrum, Parseval) {
  for (std::size_t n : {2u, 3u, 100u, 480u, 2048u, 3001u}) {
    std::vector<double> v(n);
    for (std::size_t i = 0; i < n; ++i)
      v[i] = 1.0 + std::sin(0.37 * double(i)) + 0.01 * double(i % 7);
    const double dt = 1.0 / 120.0;
    kd::SpectrumAnalyzer an(n, dt);
    const auto P = an.psd(v);
    const double lhs = std::accumulate(P.begin(), P.end(), 0.0) * an.df_hz();
    const auto w = kd::hann_window(n);
    double e = 0, s2 = 0;
    for (std::size_t i = 0; i < n; ++i) {
      e += v[i] * w[i] * v[i] * w[i];
      s2 += w[i] * w[i];
    }
    if (n == 2) {  // the window is 0 at both ends: no energy at all
      EXPECT_EQ(e, 0.0);
      continue;
    }
    EXPECT_NEAR(lhs, e / s2, 1e-12 * (e / s2)) << n;
  }
}

// A sinusoid at an exact bin frequency has its PSD peak in that bin.
TEST(Spectrum, SinusoidPeakInItsBin) {
  const double rate = 120.0;
  const std::size_t n = 2048;
  const double df = rate / double(n);
  for (std::size_t bin : {10u, 77u, 300u}) {
    std::vector<double> v(n);
    for (std::size_t i = 0; i < n; ++i)
      v[i] = std::sin(2 * std::numbers::pi * double(bin) * df * double(i) / rate);
    kd::SpectrumAnalyzer an(n, 1.0 / rate);
    const auto P = an.psd(v);
    const auto peak = std::max_element(P.begin(), P.end()) - P.begin();
    EXPECT_EQ(std::size_t(peak), bin);
  }
}

TEST(Spectrum, RejectsBadInput) {
  EXPECT_THROW(kd::SpectrumAnalyzer(1, 0.01), std::invalid_argument);
  EXPECT_THROW(kd::SpectrumAnalyzer(10, -0.01), std::invalid_argument);
  EXPECT_THROW(kd::SpectrumAnalyzer(10, NAN), std::invalid_argument);
  EXPECT_THROW(kd::SpectrumAnalyzer(10, 0.01, {-1, 0}), std::invalid_argument);
  EXPECT_THROW(kd::SpectrumAnalyzer(10, 0.01, {0, NAN}), std::invalid_argument);
  kd::SpectrumAnalyzer an(10, 0.01);
  std::vector<double> one{1.0}, many(11, 1.0), empty;
  EXPECT_THROW((void)an.psd(one), std::invalid_argument);
  EXPECT_THROW((void)an.psd(empty), std::invalid_argument);
  EXPECT_THROW((void)an.psd(many), std::invalid_argument);
  // No motion: the features are -infinity, never a made-up number.
  std::vector<double> still(10, 0.0);
  const auto f = an.features(still);
  EXPECT_TRUE(std::isinf(f.q1) && f.q1 < 0);
  EXPECT_TRUE(std::isinf(f.qc) && f.qc < 0);
}

TEST(Motion, SpeedOfKnownTrajectory) {
  // Two "joints" moving at constant velocity (3,4,0) and (0,0,0): speed 5 / dt... per frame 5.
  std::vector<double> pos;
  for (int n = 0; n < 5; ++n) {
    pos.insert(pos.end(), {3.0 * n, 4.0 * n, 0.0, 1.0, 1.0, 1.0});
  }
  const auto v = kd::motion_speed(pos, 6, 0.5);
  ASSERT_EQ(v.size(), 4u);
  for (double x : v) EXPECT_DOUBLE_EQ(x, 10.0);
}

TEST(Motion, SpeedRejectsBadInput) {
  std::vector<double> pos(12, 0.0);
  EXPECT_THROW((void)kd::motion_speed(pos, 5, 0.1), std::invalid_argument);
  EXPECT_THROW((void)kd::motion_speed(std::vector<double>(6, 0.0), 6, 0.1), std::invalid_argument);
  EXPECT_THROW((void)kd::motion_speed(pos, 6, 0.0), std::invalid_argument);
  pos[7] = NAN;
  try {
    (void)kd::motion_speed(pos, 6, 0.1);
    FAIL() << "no throw";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("frame 1 value 1"), std::string::npos) << e.what();
  }
}

TEST(Motion, StationaryTrim) {
  // mean = (0+0+4+1+4+0)/6 = 1.5, threshold 1.125: samples 2 and 4 are above.
  const std::vector<double> v{0, 0, 4, 1, 4, 0};
  EXPECT_EQ(kd::stationary_trim(v), (kd::IndexRange{2, 5}));
  EXPECT_EQ(kd::stationary_trim(std::vector<double>(4, 0.0)), (kd::IndexRange{0, 4}));
  EXPECT_EQ(kd::stationary_trim(std::vector<double>{}), (kd::IndexRange{0, 0}));
  // constant motion: nothing is above 0.75 * mean? every sample is (1 > 0.75).
  EXPECT_EQ(kd::stationary_trim(std::vector<double>(5, 1.0)), (kd::IndexRange{0, 5}));
}

// An analyzer reused for a shorter series after a longer one (a stream's window restarting)
// must give the PSD of the short series alone: the zero padding is cleared where the long one
// wrote, not assumed.
TEST(Spectrum, ReuseAfterALongerSeries) {
  std::vector<double> lng(1500), shrt(300);
  for (std::size_t i = 0; i < lng.size(); ++i) lng[i] = 2.0 + std::sin(0.05 * double(i));
  for (std::size_t i = 0; i < shrt.size(); ++i) shrt[i] = 1.0 + std::cos(0.3 * double(i));
  kd::SpectrumAnalyzer reused(2000, 1.0 / 120.0, {1, 2});
  (void)reused.features(lng);
  const auto a = reused.features(shrt);
  const std::vector<double> pa(reused.psd(shrt).begin(), reused.psd(shrt).end());
  kd::SpectrumAnalyzer fresh(2000, 1.0 / 120.0, {1, 2});
  const auto b = fresh.features(shrt);
  const auto pb = fresh.psd(shrt);
  EXPECT_EQ(a.q1, b.q1);
  EXPECT_EQ(a.qc, b.qc);
  for (std::size_t m = 0; m < pb.size(); ++m) ASSERT_EQ(pa[m], pb[m]) << m;
}

// features() sums the curvature with a reciprocal square root and Newton steps where the CPU has
// AVX-512; curvature_density() computes each bin as METHOD.md writes it. They agree to 1e-14
// relative in qc for speeds from 1e-6 to 1e40 (from 1e37 on, 1 + c1^2 passes 2^500 and those
// vectors are summed the plain way; past 1e50 the definition's (1 + c1^2)^1.5 overflows and qc is
// -inf), 300 random series at 120 Hz. With one Newton step less they are 1e-9 apart.
TEST(Spectrum, FastCurvatureSumEqualsTheDefinition) {
  std::uint64_t state = 12345;
  auto uniform = [&state] {  // (a fixed LCG: the same series on every run)
    state = state * 6364136223846793005ULL + 1442695040888963407ULL;
    return double(state >> 11) * 0x1p-53;
  };
  double worst = 0;
  for (int t = 0; t < 300; ++t) {
    const double scale = std::pow(10.0, -6.0 + 46.0 * double(t) / 299.0);
    std::vector<double> v(240);
    const double f = 0.2 + 10 * uniform(), phase = 6.28 * uniform();
    for (std::size_t i = 0; i < v.size(); ++i)
      v[i] = scale * (1.0 + 0.5 * std::sin(2 * std::numbers::pi * f * double(i) / 120.0 + phase) +
                      0.2 * uniform());
    kd::SpectrumAnalyzer an(v.size(), 1.0 / 120.0, {0, 1});
    const double qc = an.features(v).qc;
    const std::vector<double> P(an.psd(v).begin(), an.psd(v).end());
    const double ref =
        kd::weighted_log_integral(kd::curvature_density(P, an.df_hz()), an.df_hz(), 1);
    ASSERT_TRUE(std::isfinite(ref)) << scale;
    // qc is a log: its absolute error is the sum's relative error, until qc's own rounding (1e-14
    // relative: qc reaches -290 here) is larger
    worst = std::max(worst, std::abs(qc - ref) / std::max(1.0, std::abs(ref)));
  }
  EXPECT_LT(worst, 1e-14);
}
