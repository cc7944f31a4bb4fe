#pragma once
/// \file spectrum.hpp
/// Power spectrum of a motion-speed series and the features q1, qc (METHOD.md sections 4-5).
///
/// Conventions:
///   - Hann window over the N samples: w(n) = 0.5 (1 - cos(2 pi n / (N-1))), n = 0..N-1.
///   - Zero padding to N_ZP = the smallest power of two >= max(N, 2048).
///   - One-sided PSD (Heinzel et al. 2002): P(m) = c dt / S2 |V(m)|^2, c = 1 for m = 0 and
///     m = N_ZP/2, c = 2 otherwise, S2 = sum w(n)^2; units (speed)^2/Hz; f_m = m df,
///     df = 1 / (N_ZP dt).
///   - q1 = ln( sum_{m=0}^{N_ZP/2} P(m) f_m^k1 df )                        (natural log)
///   - qc = ln( sum_{m=1}^{N_ZP/2-1} |c2(m)| / (1 + c1(m)^2)^(3/2) f_m^k2 df ),
///     c1 = (P(m+1) - P(m-1)) / (2 df), c2 = (P(m+1) - 2 P(m) + P(m-1)) / df^2.
///   - f^k with f = 0 is 1 for k = 0 and 0 for k > 0. k1, k2 are real and >= 0.
///   - A series with no motion (every P = 0) has q1 = qc = -infinity.

#include <cstddef>
#include <span>
#include <vector>

#include "fft.hpp"

namespace kinespec::dsp {

/// The smallest power of two >= max(n, 2048).
[[nodiscard]] std::size_t zero_pad_length(std::size_t n) noexcept;

/// Hann window of length n >= 2 (METHOD.md section 4).
[[nodiscard]] std::vector<double> hann_window(std::size_t n);

struct FeatureWeights {
  double k1 = 0.0;  ///< frequency weight of q1, >= 0
  double k2 = 0.0;  ///< frequency weight of qc, >= 0
  bool operator==(const FeatureWeights&) const = default;
};

struct Features {
  double q1 = 0.0;  ///< motion intensity, ln((speed)^2 weighted), see file comment
  double qc = 0.0;  ///< motion complexity, ln of the weighted integrated spectrum curvature
};

/// ln( sum_m density[m] f_m^k df ), f_m = m df. Throws std::invalid_argument if k < 0 or not
/// finite.
[[nodiscard]] double weighted_log_integral(std::span<const double> density, double df_hz, double k);

/// The curvature density |c2| / (1 + c1^2)^(3/2) per bin (0 at the first and last bin), so
/// qc = weighted_log_integral(curvature_density(P, df), df, k2).
[[nodiscard]] std::vector<double> curvature_density(std::span<const double> psd, double df_hz);

/// PSD and features of motion-speed series up to a maximum length, at one sampling interval.
///
/// Plans, windows and weight tables are made in the constructor; psd() and features() never
/// allocate. The returned span is valid until the next call. One object per thread.
class SpectrumAnalyzer {
 public:
  /// max_samples >= 2, dt_s > 0 and finite, weights >= 0. Throws std::invalid_argument.
  /// `measure`: plan FFTs with FFTW_MEASURE (for analyzers used many times) or FFTW_ESTIMATE.
  SpectrumAnalyzer(std::size_t max_samples, double dt_s, FeatureWeights weights = {},
                   bool measure = true);

  /// P(m), m = 0..N_ZP/2 of the series v (2 <= v.size() <= max_samples(); values finite, which
  /// the caller guarantees). Throws std::invalid_argument on a size outside that range.
  std::span<const double> psd(std::span<const double> v);

  /// q1 and qc of v with the weights given at construction (same preconditions as psd()).
  Features features(std::span<const double> v);

  [[nodiscard]] std::size_t max_samples() const noexcept { return max_samples_; }
  [[nodiscard]] double dt_s() const noexcept { return dt_s_; }
  /// N_ZP and df of the last psd()/features() call.
  [[nodiscard]] std::size_t n_zp() const noexcept { return plans_[current_].fft.size(); }
  [[nodiscard]] double df_hz() const noexcept { return 1.0 / (double(n_zp()) * dt_s_); }

 private:
  struct Plan {
    RealFft fft;
    std::vector<double> w1;  // f_m^k1 df
    std::vector<double> w2;  // f_m^k2 df
    std::vector<double> psd;
    std::size_t zero_from = 0;  // fft input [zero_from, n_zp) is known to be zero
  };
  Plan& plan_for(std::size_t n);

  std::size_t max_samples_;
  double dt_s_;
  FeatureWeights weights_;
  std::vector<Plan> plans_;     // one per power of two from 2048 to zero_pad_length(max)
  std::vector<double> window_;  // Hann window of the last length used
  double s2_ = 0.0;
  std::size_t current_ = 0;
};

}  // namespace kinespec::dsp
