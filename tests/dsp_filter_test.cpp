// Filter design and causal / zero-phase / frequency-domain filtering against scipy.signal.
// References: tests/reference/gen_dsp_reference.py (filters.txt, sosfilt.txt, freqdomain.txt).
#include <gtest/gtest.h>

#include <cmath>
#include <complex>
#include <numbers>

#include "dsp/filter_design.hpp"
#include "dsp/offline_filter.hpp"
#include "dsp/sos_filter.hpp"
#include "reference_file.hpp"

namespace kd = kinespec::dsp;
using kinespec::test::read_reference;

namespace {

// 3 significant digits in scientific notation, for RecordProperty figures.
std::string sci(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%.3g", v);
  return b;
}

kd::FilterSpec spec_from(const kinespec::test::RefLine& l) {
  return {kd::parse_filter_kind(l.words[0]), std::stoi(l.words[1]), l.num(2), l.num(3), l.num(4)};
}

}  // namespace

// Every design of the grid (2 families x orders 1..10 x cut-offs 1..9 Hz x 30/60/120/240 Hz):
// the complex response at 20 frequencies equals scipy's sosfreqz to 1e-9, and for even orders
// (where scipy's section pairing is the same as ours) so do the coefficients.
TEST(FilterDesign, MatchesScipyAcrossTheGrid) {
  const auto ref = read_reference("filters.txt");
  ASSERT_EQ(ref.size(), 4u * 720u);
  int even_checked = 0;
  double worst_h = 0, worst_coef = 0;
  for (std::size_t i = 0; i < ref.size(); i += 4) {
    const kd::FilterSpec spec = spec_from(ref[i]);
    const kd::Sos sos = kd::design(spec);
    const auto coef = ref[i + 1].nums();
    const auto freqs = ref[i + 2].nums();
    const auto h = ref[i + 3].nums();
    ASSERT_EQ(coef.size(), 6 * sos.sections.size()) << ref[i].tag;
    for (std::size_t k = 0; k < freqs.size(); ++k) {
      const std::complex<double> mine = kd::frequency_response(sos, freqs[k], spec.sample_rate_hz);
      const double err = std::abs(mine - std::complex<double>(h[2 * k], h[2 * k + 1]));
      worst_h = std::max(worst_h, err);
      ASSERT_LT(err, 1e-9) << kd::to_string(spec.kind) << " order " << spec.order << " fc "
                           << spec.cutoff_hz << " fs " << spec.sample_rate_hz << " f " << freqs[k];
    }
    if (spec.order % 2 == 0) {
      ++even_checked;
      for (std::size_t s = 0; s < sos.sections.size(); ++s) {
        const auto& q = sos.sections[s];
        const double mine[6] = {q.b0, q.b1, q.b2, 1.0, q.a1, q.a2};
        for (int c = 0; c < 6; ++c) {
          const double err = std::abs(mine[c] - coef[6 * s + c]);
          worst_coef = std::max(worst_coef, err);
          ASSERT_LT(err, 1e-9) << "order " << spec.order << " section " << s << " coef " << c;
        }
      }
    }
  }
  EXPECT_EQ(even_checked, 360);
  RecordProperty("worst_response_error", sci(worst_h));
  RecordProperty("worst_coefficient_error", sci(worst_coef));
}

// Analytic checks independent of scipy: unit DC gain, -3 dB at the Butterworth cut-off, the
// Chebyshev pass-band edge at 1/sqrt(1+eps^2), and the odd-order first-order section layout.
TEST(FilterDesign, AnalyticGains) {
  for (int order = 1; order <= 10; ++order) {
    const kd::Sos b = kd::design({kd::FilterKind::butterworth, order, 5.0, 100.0, 0.5});
    EXPECT_NEAR(kd::dc_gain(b), 1.0, 1e-12);
    EXPECT_NEAR(std::abs(kd::frequency_response(b, 5.0, 100.0)), 1.0 / std::sqrt(2.0), 1e-12);
    EXPECT_EQ(b.sections.size(), std::size_t((order + 1) / 2));
    const double rp = 1.0;
    const kd::Sos c = kd::design({kd::FilterKind::chebyshev1, order, 5.0, 100.0, rp});
    const double edge = 1.0 / std::sqrt(std::pow(10.0, rp / 10.0));
    EXPECT_NEAR(std::abs(kd::frequency_response(c, 5.0, 100.0)), edge, 1e-10);
    EXPECT_NEAR(kd::dc_gain(c), order % 2 ? 1.0 : edge, 1e-10);
    if (order % 2) {
      EXPECT_EQ(b.sections.front().a2, 0.0);
      EXPECT_EQ(b.sections.front().b2, 0.0);
    }
  }
}

TEST(FilterDesign, RejectsOutOfRangeParameters) {
  auto msg = [](kd::FilterSpec s) {
    try {
      (void)kd::design(s);
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("no exception");
  };
  EXPECT_NE(msg({kd::FilterKind::butterworth, 0, 6, 120, 0.5}).find("order = 0"),
            std::string::npos);
  EXPECT_NE(msg({kd::FilterKind::butterworth, 11, 6, 120, 0.5}).find("order = 11"),
            std::string::npos);
  EXPECT_NE(msg({kd::FilterKind::butterworth, 4, 60, 120, 0.5}).find("Nyquist"), std::string::npos);
  EXPECT_NE(msg({kd::FilterKind::butterworth, 4, 70, 120, 0.5}).find("cutoff_hz = 70"),
            std::string::npos);
  EXPECT_NE(msg({kd::FilterKind::butterworth, 4, 0, 120, 0.5}).find("cutoff_hz"),
            std::string::npos);
  EXPECT_NE(msg({kd::FilterKind::butterworth, 4, 6, -120, 0.5}).find("sample_rate_hz = -120"),
            std::string::npos);
  EXPECT_NE(msg({kd::FilterKind::butterworth, 4, 6, NAN, 0.5}).find("sample_rate_hz"),
            std::string::npos);
  EXPECT_NE(msg({kd::FilterKind::chebyshev1, 4, 6, 120, 0.0}).find("ripple_db = 0"),
            std::string::npos);
  EXPECT_NE(msg({kd::FilterKind::chebyshev1, 4, 6, 120, NAN}).find("ripple_db"), std::string::npos);
  EXPECT_THROW((void)kd::parse_filter_kind("bessel"), std::invalid_argument);
}

// The multi-channel bank, fed frame by frame, equals scipy's sosfilt(sos, x, zi=sosfilt_zi*x[0])
// per channel; sosfiltfilt equals scipy's sosfiltfilt.
TEST(SosFilterBank, MatchesScipySosfiltAndSosfiltfilt) {
  const auto ref = read_reference("sosfilt.txt");
  ASSERT_EQ(ref.size(), 16u);
  for (std::size_t i = 0; i < ref.size(); i += 4) {
    const kd::FilterSpec spec = spec_from(ref[i]);
    const std::size_t channels = std::stoul(ref[i].words[5]);
    const std::size_t n = std::stoul(ref[i].words[6]);
    const auto x = ref[i + 1].nums();  // channel-major
    const auto y = ref[i + 2].nums();
    const auto z = ref[i + 3].nums();
    kd::SosFilterBank bank(kd::design(spec), channels);
    std::vector<double> in(channels), out(channels);
    for (std::size_t t = 0; t < n; ++t) {
      for (std::size_t c = 0; c < channels; ++c) in[c] = x[c * n + t];
      bank.process(in, out);
      for (std::size_t c = 0; c < channels; ++c) {
        ASSERT_NEAR(out[c], y[c * n + t], 1e-9) << "sample " << t << " channel " << c;
      }
    }
    for (std::size_t c = 0; c < channels; ++c) {
      const std::vector<double> xc(x.begin() + long(c * n), x.begin() + long((c + 1) * n));
      const auto zz = kd::sosfiltfilt(kd::design(spec), xc);
      for (std::size_t t = 0; t < n; ++t) ASSERT_NEAR(zz[t], z[c * n + t], 1e-9) << t;
    }
  }
}

// A constant input through a freshly primed bank stays exactly constant (no start transient),
// and reset() re-primes it at the next frame's value.
TEST(SosFilterBank, StartsAtSteadyState) {
  kd::SosFilterBank bank(kd::design({kd::FilterKind::chebyshev1, 5, 3.0, 120.0, 0.5}), 3);
  std::vector<double> in{1.5, -2.0, 1000.0}, out(3);
  for (int t = 0; t < 50; ++t) {
    bank.process(in, out);
    for (int c = 0; c < 3; ++c) ASSERT_NEAR(out[c], in[c] * kd::dc_gain(bank.sos()), 1e-9);
  }
  bank.reset();
  in = {7.0, 7.0, 7.0};
  bank.process(in, out);
  EXPECT_NEAR(out[0], 7.0 * kd::dc_gain(bank.sos()), 1e-9);
  EXPECT_THROW(kd::SosFilterBank(bank.sos(), 0), std::invalid_argument);
}

// Frequency-domain Gaussian, ideal and Butterworth-magnitude filtering against a numpy
// implementation of the same convention (odd extension, power-of-two FFT).
TEST(OfflineFilter, FrequencyDomainMatchesNumpy) {
  const auto ref = read_reference("freqdomain.txt");
  ASSERT_EQ(ref.size(), 9u);
  for (std::size_t i = 0; i < ref.size(); i += 3) {
    kd::OfflineFilterSpec s;
    s.family = kd::parse_filter_family(ref[i].words[0]);
    s.application = kd::FilterApplication::frequency_domain;
    s.cutoff_hz = ref[i].num(1);
    s.order = 4;
    const kd::OfflineFilter f(s, ref[i].num(2));
    const auto y = f.apply(ref[i + 1].nums());
    const auto expect = ref[i + 2].nums();
    ASSERT_EQ(y.size(), expect.size());
    for (std::size_t t = 0; t < y.size(); ++t) ASSERT_NEAR(y[t], expect[t], 1e-10) << t;
  }
}

// The Gaussian's -3 dB convention, seen on sinusoids: amplitude 1/sqrt(2) at f_c (mid-series,
// away from the ends), and a sinusoid above an ideal cut-off is removed.
TEST(OfflineFilter, GaussianAndIdealConventions) {
  const double fs = 120, fc = 4;
  std::vector<double> x(1200);
  for (std::size_t i = 0; i < x.size(); ++i) x[i] = std::sin(2 * std::numbers::pi * fc * i / fs);
  kd::OfflineFilterSpec g{kd::FilterFamily::gaussian, kd::FilterApplication::frequency_domain, 4,
                          fc, 0.5};
  const auto y = kd::OfflineFilter(g, fs).apply(x);
  // amplitude from the RMS over 12 whole periods (360 samples) in the middle of the series
  double energy = 0;
  for (std::size_t i = 420; i < 780; ++i) energy += y[i] * y[i];
  EXPECT_NEAR(std::sqrt(2 * energy / 360), 1 / std::sqrt(2.0), 1e-4);
  kd::OfflineFilterSpec ideal = g;
  ideal.family = kd::FilterFamily::ideal;
  ideal.cutoff_hz = 3.0;
  const auto z = kd::OfflineFilter(ideal, fs).apply(x);
  double rest = 0;
  for (std::size_t i = 400; i < 800; ++i) rest = std::max(rest, std::abs(z[i]));
  EXPECT_LT(rest, 0.02);
  kd::OfflineFilterSpec bad = g;
  bad.application = kd::FilterApplication::causal;
  EXPECT_THROW(kd::OfflineFilter(bad, fs), std::invalid_argument);
  bad = g;
  bad.cutoff_hz = 60;
  EXPECT_THROW(kd::OfflineFilter(bad, fs), std::invalid_argument);
}
