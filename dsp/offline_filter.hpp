#pragma once
/// \file offline_filter.hpp
/// Jitter low-pass filters for offline clips (the study): all four families of METHOD.md
/// section 3, each applied in one of three ways.

#include <span>
#include <string>
#include <vector>

#include "filter_design.hpp"

namespace kinespec::dsp {

enum class FilterFamily { gaussian, ideal, butterworth, chebyshev1 };

/// How an offline filter is applied to a whole series.
///  - causal: the IIR cascade run forwards from steady state (what the live node does);
///  - zero_phase: forward-backward (sosfiltfilt conventions; magnitude |H|^2);
///  - frequency_domain: the series is multiplied in the frequency domain by a real gain G(f):
///    Gaussian G = exp(-(ln 2 / 2) (f / fc)^2) (so |G(fc)|^2 = 1/2, the -3 dB point); ideal
///    G = 1 for f <= fc, else 0; Butterworth / Chebyshev I G = |H(f)| of the designed cascade.
/// Gaussian and ideal have only the frequency-domain form; choosing causal or zero_phase for them
/// is an error.
enum class FilterApplication { causal, zero_phase, frequency_domain };

[[nodiscard]] FilterFamily parse_filter_family(const std::string& name);
[[nodiscard]] const char* to_string(FilterFamily f) noexcept;
[[nodiscard]] FilterApplication parse_filter_application(const std::string& name);
/// Butterworth and Chebyshev I (IIR: any application); the others are frequency-domain only.
[[nodiscard]] bool is_iir(FilterFamily f) noexcept;
[[nodiscard]] const char* to_string(FilterApplication a) noexcept;

/// A fully specified offline filter. order / ripple_db are used by the IIR families only.
struct OfflineFilterSpec {
  FilterFamily family = FilterFamily::butterworth;
  FilterApplication application = FilterApplication::zero_phase;
  int order = 4;
  double cutoff_hz = 6.0;
  double ripple_db = 0.5;
  bool operator==(const OfflineFilterSpec&) const = default;
};

/// Real gain G(f) applied in the frequency domain (see FilterApplication).
[[nodiscard]] double frequency_domain_gain(const OfflineFilterSpec& spec, const Sos* sos,
                                           double f_hz, double sample_rate_hz);

/// An offline filter for series sampled at one rate. The constructor validates the spec (cut-off
/// below Nyquist, order, ripple) and throws std::invalid_argument naming what is wrong.
/// Frequency-domain filtering extends the series by odd reflection of L-1 samples at each end
/// (keeping the circular convolution away from the ends), zero-pads to a power of two, multiplies
/// the spectrum by G(f_m), inverts and crops. Safe to call apply() from several threads.
class OfflineFilter {
 public:
  OfflineFilter(const OfflineFilterSpec& spec, double sample_rate_hz);
  [[nodiscard]] std::vector<double> apply(std::span<const double> x) const;
  /// Filters every column of a row-major block of frames x `channels` values (FFT plans made
  /// once for all columns). Same result as apply() per column.
  [[nodiscard]] std::vector<double> apply_columns(std::span<const double> frames,
                                                  std::size_t channels) const;
  [[nodiscard]] const OfflineFilterSpec& spec() const noexcept { return spec_; }
  /// The designed cascade (IIR families; empty for Gaussian and ideal).
  [[nodiscard]] const Sos& sos() const noexcept { return sos_; }

 private:
  OfflineFilterSpec spec_;
  double sample_rate_hz_;
  Sos sos_;  // IIR families only
};

/// Frequency-domain filtering of every column of a frames x `channels` block by several specs
/// at once: each column's spectrum is computed once and reused for every spec (the study's
/// Gaussian and ideal filters at nine cut-offs). Returns one filtered block per spec, identical
/// to OfflineFilter(spec, rate).apply_columns(). Every spec must be valid at this rate and have
/// application frequency_domain (throws std::invalid_argument otherwise).
[[nodiscard]] std::vector<std::vector<double>> filter_frequency_domain_many(
    std::span<const double> frames, std::size_t channels, double sample_rate_hz,
    const std::vector<OfflineFilterSpec>& specs);

}  // namespace kinespec::dsp
