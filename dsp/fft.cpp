#include "fft.hpp"

#include <fftw3.h>

#include <mutex>
#include <stdexcept>
#include <string>

namespace kinespec::dsp {
namespace {
// FFTW's planner is not thread-safe; plan execution is.
std::mutex& planner_mutex() {
  static std::mutex m;
  return m;
}

// An FFTW plan with its input and output buffers (FFTW-aligned), freed together under the
// planner lock.
template <class In, class Out>
struct PlanAndBuffers {
  std::size_t n = 0;
  In* in = nullptr;
  Out* out = nullptr;
  fftw_plan plan = nullptr;
  PlanAndBuffers() = default;
  PlanAndBuffers(const PlanAndBuffers&) = delete;
  PlanAndBuffers& operator=(const PlanAndBuffers&) = delete;
  ~PlanAndBuffers() {
    std::lock_guard lock(planner_mutex());
    if (plan) fftw_destroy_plan(plan);
    fftw_free(in);
    fftw_free(out);
  }
};
}  // namespace

struct RealFft::Impl : PlanAndBuffers<double, fftw_complex> {};
struct InverseRealFft::Impl : PlanAndBuffers<fftw_complex, double> {};

RealFft::RealFft(std::size_t n, bool measure) : impl_(std::make_unique<Impl>()) {
  if (n < 2) throw std::invalid_argument("RealFft: n = " + std::to_string(n) + ", need >= 2");
  impl_->n = n;
  std::lock_guard lock(planner_mutex());
  impl_->in = fftw_alloc_real(n);
  impl_->out = fftw_alloc_complex(n / 2 + 1);
  if (!impl_->in || !impl_->out) throw std::runtime_error("RealFft: out of memory");
  // FFTW_MEASURE would overwrite the buffers while planning; they hold nothing yet.
  impl_->plan =
      fftw_plan_dft_r2c_1d(static_cast<int>(n), impl_->in, impl_->out,
                           (measure ? FFTW_MEASURE : FFTW_ESTIMATE) | FFTW_PRESERVE_INPUT);
  if (!impl_->plan)
    throw std::runtime_error("RealFft: FFTW could not plan n = " + std::to_string(n));
  std::fill(impl_->in, impl_->in + n, 0.0);
}
RealFft::~RealFft() = default;
RealFft::RealFft(RealFft&&) noexcept = default;
RealFft& RealFft::operator=(RealFft&&) noexcept = default;
std::size_t RealFft::size() const noexcept { return impl_->n; }
std::span<double> RealFft::input() noexcept { return {impl_->in, impl_->n}; }
std::span<const std::complex<double>> RealFft::output() const noexcept {
  return {reinterpret_cast<const std::complex<double>*>(impl_->out), impl_->n / 2 + 1};
}
void RealFft::execute() noexcept { fftw_execute(impl_->plan); }

InverseRealFft::InverseRealFft(std::size_t n) : impl_(std::make_unique<Impl>()) {
  if (n < 2)
    throw std::invalid_argument("InverseRealFft: n = " + std::to_string(n) + ", need >= 2");
  impl_->n = n;
  std::lock_guard lock(planner_mutex());
  impl_->in = fftw_alloc_complex(n / 2 + 1);
  impl_->out = fftw_alloc_real(n);
  if (!impl_->in || !impl_->out) throw std::runtime_error("InverseRealFft: out of memory");
  impl_->plan = fftw_plan_dft_c2r_1d(static_cast<int>(n), impl_->in, impl_->out, FFTW_ESTIMATE);
  if (!impl_->plan)
    throw std::runtime_error("InverseRealFft: FFTW could not plan n = " + std::to_string(n));
}
InverseRealFft::~InverseRealFft() = default;
InverseRealFft::InverseRealFft(InverseRealFft&&) noexcept = default;
InverseRealFft& InverseRealFft::operator=(InverseRealFft&&) noexcept = default;
std::size_t InverseRealFft::size() const noexcept { return impl_->n; }
std::span<std::complex<double>> InverseRealFft::input() noexcept {
  return {reinterpret_cast<std::complex<double>*>(impl_->in), impl_->n / 2 + 1};
}
std::span<const double> InverseRealFft::output() const noexcept { return {impl_->out, impl_->n}; }
void InverseRealFft::execute() noexcept { fftw_execute(impl_->plan); }

}  // namespace kinespec::dsp
