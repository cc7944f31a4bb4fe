#include "spectrum.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <stdexcept>
#include <string>

#include "simd.hpp"

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#include <immintrin.h>
#define KINESPEC_AVX512_CURVATURE 1
#endif

namespace kinespec::dsp {
namespace {
constexpr std::size_t kMinZeroPad = 2048;

void check_weight(double k, const char* name) {
  if (!std::isfinite(k) || k < 0) {
    throw std::invalid_argument(std::string(name) + " = " + std::to_string(k) +
                                " must be finite and >= 0");
  }
}

// The curvature of the PSD at bin m, METHOD.md's c(m) = |P''| / (1 + P'^2)^(3/2) with central
// differences (inv_2df = 1 / (2 df), inv_df2 = 1 / df^2). Inlined into the vectorised loop below.
[[gnu::always_inline]] inline double curvature_at(const double* P, std::size_t m, double inv_2df,
                                                  double inv_df2) {
  const double c1 = (P[m + 1] - P[m - 1]) * inv_2df;
  const double c2 = (P[m + 1] - 2.0 * P[m] + P[m - 1]) * inv_df2;
  const double s = 1.0 + c1 * c1;
  return std::abs(c2) / (s * std::sqrt(s));
}

// The Hann window's sample i of n (symmetric: w(0) = w(n-1) = 0).
double hann(std::size_t i, std::size_t n) {
  return 0.5 * (1.0 - std::cos(2.0 * std::numbers::pi * double(i) / double(n - 1)));
}

#ifdef KINESPEC_AVX512_CURVATURE
// sc of curvature_sum() eight bins at a time, without a square root or a division: (1 + c1^2)^-1/2
// from AVX-512's reciprocal square root (relative error < 2^-14) and two Newton steps
// (y <- y (3/2 - s y^2 / 2): 2^-28, then the rounding of the arithmetic). Each term is then within
// 4 units in the last place of curvature_at()'s, and the sum, of terms >= 0, within 1e-15
// relative: q1 and qc differ from the other builds' in their last bits, not in what they say.
// A vector where 1 + c1^2 exceeds 2^500 (y^3 would leave the range of doubles) or is not finite
// is computed as curvature_at() does.
// 0.35 us a spectrum of 1025 bins against 0.84 us with the vectorised sqrt and division.
// (GCC 12 warns of the intrinsics' own undefined vectors, its bug 105593.)
#if !defined(__clang__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wuninitialized"
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif
__attribute__((target("avx512f"))) double curvature_sum_avx512(const double* P, const double* w2,
                                                               std::size_t bins, double inv_2df,
                                                               double inv_df2) {
  const __m512d a = _mm512_set1_pd(inv_2df), b = _mm512_set1_pd(inv_df2);
  const __m512d one = _mm512_set1_pd(1.0), two = _mm512_set1_pd(2.0);
  const __m512d half = _mm512_set1_pd(0.5), three_halves = _mm512_set1_pd(1.5);
  const __m512d large = _mm512_set1_pd(0x1p500);
  __m512d acc = _mm512_setzero_pd();
  std::size_t m = 1;
  for (; m + 8 < bins; m += 8) {
    const __m512d before = _mm512_loadu_pd(P + m - 1), at = _mm512_loadu_pd(P + m);
    const __m512d after = _mm512_loadu_pd(P + m + 1);
    const __m512d c1 = _mm512_mul_pd(_mm512_sub_pd(after, before), a);
    // (in curvature_at()'s order: the second difference cancels, its rounding must be the same)
    const __m512d c2 =
        _mm512_mul_pd(_mm512_add_pd(_mm512_sub_pd(after, _mm512_mul_pd(two, at)), before), b);
    const __m512d s = _mm512_add_pd(_mm512_mul_pd(c1, c1), one);
    __m512d inv_s15;
    if (_mm512_cmp_pd_mask(s, large, _CMP_LE_OQ) == 0xFF) {
      const __m512d hs = _mm512_mul_pd(half, s);
      __m512d y = _mm512_rsqrt14_pd(s);
      y = _mm512_mul_pd(y, _mm512_fnmadd_pd(hs, _mm512_mul_pd(y, y), three_halves));
      y = _mm512_mul_pd(y, _mm512_fnmadd_pd(hs, _mm512_mul_pd(y, y), three_halves));
      inv_s15 = _mm512_mul_pd(_mm512_mul_pd(y, y), y);
    } else {
      inv_s15 = _mm512_div_pd(one, _mm512_mul_pd(s, _mm512_sqrt_pd(s)));
    }
    acc = _mm512_fmadd_pd(_mm512_mul_pd(_mm512_abs_pd(c2), inv_s15), _mm512_loadu_pd(w2 + m), acc);
  }
  double sc = _mm512_reduce_add_pd(acc);
  for (; m + 1 < bins; ++m) sc += curvature_at(P, m, inv_2df, inv_df2) * w2[m];
  return sc;
}
#if !defined(__clang__)
#pragma GCC diagnostic pop
#endif

const bool kAvx512 = [] {
  __builtin_cpu_init();  // (this runs as a static initialiser)
  return __builtin_cpu_supports("avx512f") != 0;
}();
#endif

// P(m) = 2 scale |X(m)|^2 of the FFT's interleaved re, im; DC and Nyquist bins counted once.
// (KINESPEC_CLONES: baseline x86-64 takes two bins at a time, AVX-512 eight.)
KINESPEC_CLONES
void one_sided_power(const double* out, std::size_t bins, double scale, double* P) {
  for (std::size_t m = 0; m < bins; ++m) {
    P[m] = 2.0 * scale * (out[2 * m] * out[2 * m] + out[2 * m + 1] * out[2 * m + 1]);
  }
  P[0] *= 0.5;
  P[bins - 1] *= 0.5;
}

// s1 = sum P w1 of features(), in 16 partial sums so the loop vectorises without reassociating
// floating point (with 4 it waited on its additions: 0.39 us against 0.13 us).
KINESPEC_CLONES double weighted_sum(const double* P, const double* w1, std::size_t bins) {
  double s1[16] = {};
  std::size_t m = 0;
  for (; m + 16 <= bins; m += 16) {
    for (int k = 0; k < 16; ++k) s1[k] += P[m + k] * w1[m + k];
  }
  for (; m < bins; ++m) s1[0] += P[m] * w1[m];
  for (int half = 8; half > 0; half /= 2)
    for (int k = 0; k < half; ++k) s1[k] += s1[k + half];
  return s1[0];
}

// sc = sum |c2| w2 / (1 + c1^2)^1.5 of features() where AVX-512 is missing, in 4 partial sums
// (the sqrt and division dominate).
KINESPEC_CLONES double curvature_sum(const double* P, const double* w2, std::size_t bins,
                                     double inv_2df, double inv_df2) {
  double sc[4] = {0, 0, 0, 0};
  std::size_t m = 1;
  for (; m + 4 < bins; m += 4) {
    for (int k = 0; k < 4; ++k) sc[k] += curvature_at(P, m + k, inv_2df, inv_df2) * w2[m + k];
  }
  for (; m + 1 < bins; ++m) sc[0] += curvature_at(P, m, inv_2df, inv_df2) * w2[m];
  return (sc[0] + sc[1]) + (sc[2] + sc[3]);
}

// f^k with 0^0 = 1.
double freq_pow(double f, double k) { return k == 0.0 ? 1.0 : std::pow(f, k); }
}  // namespace

std::size_t zero_pad_length(std::size_t n) noexcept {
  std::size_t p = kMinZeroPad;
  while (p < n) p *= 2;
  return p;
}

std::vector<double> hann_window(std::size_t n) {
  if (n < 2) throw std::invalid_argument("hann_window: n = " + std::to_string(n) + ", need >= 2");
  std::vector<double> w(n);
  for (std::size_t i = 0; i < n; ++i) w[i] = hann(i, n);
  return w;
}

double weighted_log_integral(std::span<const double> density, double df_hz, double k) {
  check_weight(k, "frequency weight k");
  double sum = 0.0;
  for (std::size_t m = 0; m < density.size(); ++m) {
    sum += density[m] * freq_pow(double(m) * df_hz, k);
  }
  return std::log(sum * df_hz);
}

std::vector<double> curvature_density(std::span<const double> psd, double df_hz) {
  std::vector<double> c(psd.size(), 0.0);
  for (std::size_t m = 1; m + 1 < psd.size(); ++m)
    c[m] = curvature_at(psd.data(), m, 0.5 / df_hz, 1.0 / (df_hz * df_hz));
  return c;
}

SpectrumAnalyzer::SpectrumAnalyzer(std::size_t max_samples, double dt_s, FeatureWeights weights,
                                   bool measure)
    : max_samples_(max_samples), dt_s_(dt_s), weights_(weights) {
  if (max_samples < 2) {
    throw std::invalid_argument("SpectrumAnalyzer: max_samples = " + std::to_string(max_samples) +
                                ", need >= 2");
  }
  if (!std::isfinite(dt_s) || dt_s <= 0) {
    throw std::invalid_argument("SpectrumAnalyzer: dt_s = " + std::to_string(dt_s) +
                                " must be finite and > 0");
  }
  check_weight(weights.k1, "k1");
  check_weight(weights.k2, "k2");
  for (std::size_t n = kMinZeroPad; n <= zero_pad_length(max_samples); n *= 2) {
    Plan p{RealFft(n, measure), {}, {}, std::vector<double>(n / 2 + 1)};
    const double df = 1.0 / (double(n) * dt_s);
    p.w1.resize(n / 2 + 1);
    p.w2.resize(n / 2 + 1);
    for (std::size_t m = 0; m <= n / 2; ++m) {
      p.w1[m] = freq_pow(double(m) * df, weights.k1) * df;
      p.w2[m] = freq_pow(double(m) * df, weights.k2) * df;
    }
    plans_.push_back(std::move(p));
  }
  window_.reserve(max_samples);
}

SpectrumAnalyzer::Plan& SpectrumAnalyzer::plan_for(std::size_t n) {
  std::size_t i = 0;
  while (plans_[i].fft.size() < n) ++i;
  current_ = i;
  return plans_[i];
}

std::span<const double> SpectrumAnalyzer::psd(std::span<const double> v) {
  const std::size_t n = v.size();
  if (n < 2 || n > max_samples_) {
    throw std::invalid_argument("SpectrumAnalyzer::psd: series of " + std::to_string(n) +
                                " samples, need 2.." + std::to_string(max_samples_));
  }
  if (window_.size() != n) {  // capacity reserved: no allocation
    window_.resize(n);
    s2_ = 0.0;
    for (std::size_t i = 0; i < n; ++i) {
      window_[i] = hann(i, n);
      s2_ += window_[i] * window_[i];
    }
  }
  Plan& p = plan_for(n);
  double* in = p.fft.input().data();
  const double* w = window_.data();
  for (std::size_t i = 0; i < n; ++i) in[i] = v[i] * w[i];
  // The zero padding: only what an earlier, longer series left behind needs clearing.
  if (n < p.zero_from) std::fill(in + n, in + p.zero_from, 0.0);
  p.zero_from = n;
  p.fft.execute();
  // Interleaved re, im of the n_zp/2 + 1 outputs.
  const double* out = reinterpret_cast<const double*>(p.fft.output().data());
  const std::size_t bins = p.psd.size();
  one_sided_power(out, bins, dt_s_ / s2_, p.psd.data());
  return p.psd;
}

Features SpectrumAnalyzer::features(std::span<const double> v) {
  const double* P = psd(v).data();
  const Plan& p = plans_[current_];
  const std::size_t bins = p.psd.size();
  const double df = 1.0 / (double(p.fft.size()) * dt_s_);
  const double s1 = weighted_sum(P, p.w1.data(), bins);
#ifdef KINESPEC_AVX512_CURVATURE
  const double sc = kAvx512 ? curvature_sum_avx512(P, p.w2.data(), bins, 0.5 / df, 1.0 / (df * df))
                            : curvature_sum(P, p.w2.data(), bins, 0.5 / df, 1.0 / (df * df));
#else
  const double sc = curvature_sum(P, p.w2.data(), bins, 0.5 / df, 1.0 / (df * df));
#endif
  return {std::log(s1), std::log(sc)};
}

}  // namespace kinespec::dsp
