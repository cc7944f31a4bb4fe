#pragma once
/// \file sos_filter.hpp
/// Causal filtering of many channels through one cascade of second-order sections.

#include <cstddef>
#include <span>
#include <vector>

#include "filter_design.hpp"

namespace kinespec::dsp {

/// Runs one Sos cascade over `channels` independent channels (e.g. 16 joints x 3 axes), one
/// frame (one sample per channel) at a time, in transposed direct form II per section:
///
///     y  = b0 x + z1
///     z1 = b1 x - a1 y + z2
///     z2 = b2 x - a2 y
///
/// The first frame after construction or reset() sets every section to the steady state of a
/// constant input equal to that frame (as scipy.signal.sosfilt_zi(sos) * x[0] does), so a signal
/// that starts at a non-zero position produces no start-up transient.
///
/// Owns a copy of the coefficients and its delay lines (rule of zero, freely copyable).
/// All allocation happens in the constructor; process() never allocates and never throws.
/// Not thread-safe: one owner thread calls it.
class SosFilterBank {
 public:
  /// Throws std::invalid_argument if channels == 0 or sos has no section.
  SosFilterBank(Sos sos, std::size_t channels);

  /// Filters one frame. Precondition: in.size() == out.size() == channels() (in may alias out).
  void process(std::span<const double> in, std::span<double> out) noexcept;

  /// Forgets the state; the next frame re-primes it at steady state.
  void reset() noexcept { primed_ = false; }

  [[nodiscard]] std::size_t channels() const noexcept { return channels_; }
  [[nodiscard]] const Sos& sos() const noexcept { return sos_; }

 private:
  void prime(std::span<const double> x0) noexcept;

  Sos sos_;
  std::size_t channels_;
  std::vector<double> zi1_, zi2_;  // per-section steady-state factors for a unit input
  std::vector<double> z1_, z2_;    // [section * channels + channel]
  bool primed_ = false;
};

/// Filters one series causally, starting at steady state for x[0] (sosfilt with zi * x[0]).
[[nodiscard]] std::vector<double> sosfilt_steady(const Sos& sos, std::span<const double> x);

/// Zero-phase forward-backward filtering, the same convention as scipy.signal.sosfiltfilt with
/// its defaults: odd extension of padlen = 3 * (2 * sections + 1 - min(#b2==0, #a2==0)) samples
/// at each end (shortened to x.size() - 1 when the series is shorter than that; scipy refuses
/// such series), forward pass from steady state for the first padded sample, backward pass from
/// steady state for the last forward output, padding removed. The magnitude response is |H|^2.
/// Throws std::invalid_argument if x has fewer than 2 samples.
[[nodiscard]] std::vector<double> sosfiltfilt(const Sos& sos, std::span<const double> x);

}  // namespace kinespec::dsp
