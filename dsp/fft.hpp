#pragma once
/// \file fft.hpp
/// Real-input FFT of a fixed length, FFTW behind a move-only RAII owner.

#include <complex>
#include <cstddef>
#include <memory>
#include <span>

namespace kinespec::dsp {

/// Forward real-to-complex FFT of length n (n/2+1 outputs), unnormalised:
///   X[m] = sum_n x[n] exp(-2 pi j m n / N).
/// The plan and the aligned buffers are made once in the constructor (plan creation is
/// serialised internally, so constructors may run on several threads); execute() only runs the
/// plan and never allocates. One object is used by one thread at a time.
class RealFft {
 public:
  /// Throws std::invalid_argument if n < 2, std::runtime_error if FFTW cannot plan.
  /// `measure` = FFTW_MEASURE (slower to plan, faster to run: for plans used many times);
  /// otherwise FFTW_ESTIMATE.
  explicit RealFft(std::size_t n, bool measure = true);
  ~RealFft();
  RealFft(RealFft&&) noexcept;
  RealFft& operator=(RealFft&&) noexcept;
  RealFft(const RealFft&) = delete;
  RealFft& operator=(const RealFft&) = delete;

  [[nodiscard]] std::size_t size() const noexcept;
  /// The n real inputs; fill, then execute(). execute() leaves them as they are.
  [[nodiscard]] std::span<double> input() noexcept;
  /// The n/2+1 complex outputs of the last execute().
  [[nodiscard]] std::span<const std::complex<double>> output() const noexcept;
  void execute() noexcept;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// Inverse complex-to-real FFT of length n (n/2+1 inputs), unnormalised (the result is n times
/// the signal). Same ownership and threading rules as RealFft.
class InverseRealFft {
 public:
  explicit InverseRealFft(std::size_t n);
  ~InverseRealFft();
  InverseRealFft(InverseRealFft&&) noexcept;
  InverseRealFft& operator=(InverseRealFft&&) noexcept;
  InverseRealFft(const InverseRealFft&) = delete;
  InverseRealFft& operator=(const InverseRealFft&) = delete;

  [[nodiscard]] std::size_t size() const noexcept;
  [[nodiscard]] std::span<std::complex<double>> input() noexcept;
  [[nodiscard]] std::span<const double> output() const noexcept;
  void execute() noexcept;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace kinespec::dsp
