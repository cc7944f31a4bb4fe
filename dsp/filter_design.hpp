#pragma once
/// \file filter_design.hpp
/// Low-pass IIR filter design (Butterworth, Chebyshev type I) as cascaded second-order sections.
///
/// Design is a pure function from a FilterSpec to an Sos value. The method is the classic one
/// scipy.signal uses: analog prototype poles -> frequency scaling to the pre-warped cut-off ->
/// bilinear transform -> sections of conjugate pole pairs (plus one first-order section for odd
/// orders), every zero at z = -1, the overall gain in the first section, sections ordered with the
/// poles farthest from the unit circle first.
///
/// Cut-off conventions:
///   - Butterworth: cutoff_hz is the -3 dB point (|H| = 1/sqrt(2)).
///   - Chebyshev I: cutoff_hz is the pass-band edge, where |H| = 1/sqrt(1 + eps^2) with
///     eps^2 = 10^(ripple_db/10) - 1; the pass band ripples between that and 1.

#include <complex>
#include <string>
#include <vector>

namespace kinespec::dsp {

enum class FilterKind { butterworth, chebyshev1 };

/// Parses "butterworth" / "chebyshev1" (also "butter", "cheby1"). Throws std::invalid_argument.
[[nodiscard]] FilterKind parse_filter_kind(const std::string& name);
[[nodiscard]] const char* to_string(FilterKind kind) noexcept;

/// What to design. Valid ranges (checked by design()): order 1..10, sample_rate_hz > 0 and finite,
/// 0 < cutoff_hz < sample_rate_hz / 2, ripple_db in (0, 40] (Chebyshev I only).
struct FilterSpec {
  FilterKind kind = FilterKind::butterworth;
  int order = 4;
  double cutoff_hz = 6.0;
  double sample_rate_hz = 120.0;
  double ripple_db = 0.5;
  bool operator==(const FilterSpec&) const = default;
};

/// One second-order section, a0 normalised to 1:
///   H(z) = (b0 + b1 z^-1 + b2 z^-2) / (1 + a1 z^-1 + a2 z^-2).
/// A first-order section has b2 = a2 = 0.
struct Biquad {
  double b0 = 1, b1 = 0, b2 = 0, a1 = 0, a2 = 0;
  bool operator==(const Biquad&) const = default;
};

/// A cascade of sections, applied in order. A copyable, comparable value.
struct Sos {
  std::vector<Biquad> sections;
  bool operator==(const Sos&) const = default;
};

/// Designs the low-pass filter. Throws std::invalid_argument naming the parameter, its value and
/// the limit when the spec is out of range.
[[nodiscard]] Sos design(const FilterSpec& spec);

/// Throws std::invalid_argument if the spec is out of range; design() calls it.
void validate(const FilterSpec& spec);

/// H(e^{j 2 pi f / fs}) of the cascade.
[[nodiscard]] std::complex<double> frequency_response(const Sos& sos, double f_hz,
                                                      double sample_rate_hz) noexcept;

/// H(1), the cascade's gain at 0 Hz.
[[nodiscard]] double dc_gain(const Sos& sos) noexcept;

}  // namespace kinespec::dsp
