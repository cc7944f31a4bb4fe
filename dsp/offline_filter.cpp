#include "offline_filter.hpp"

#include <cmath>
#include <numbers>
#include <stdexcept>

#include "fft.hpp"
#include "sos_filter.hpp"

namespace kinespec::dsp {

FilterFamily parse_filter_family(const std::string& name) {
  if (name == "gaussian") return FilterFamily::gaussian;
  if (name == "ideal") return FilterFamily::ideal;
  if (name == "butterworth" || name == "butter") return FilterFamily::butterworth;
  if (name == "chebyshev1" || name == "cheby1") return FilterFamily::chebyshev1;
  throw std::invalid_argument("filter family: unknown '" + name +
                              "' (expected gaussian, ideal, butterworth or chebyshev1)");
}

const char* to_string(FilterFamily f) noexcept {
  switch (f) {
    case FilterFamily::gaussian: return "gaussian";
    case FilterFamily::ideal: return "ideal";
    case FilterFamily::butterworth: return "butterworth";
    case FilterFamily::chebyshev1: return "chebyshev1";
  }
  return "?";
}

FilterApplication parse_filter_application(const std::string& name) {
  if (name == "causal") return FilterApplication::causal;
  if (name == "zero-phase" || name == "zero_phase") return FilterApplication::zero_phase;
  if (name == "frequency-domain" || name == "frequency_domain")
    return FilterApplication::frequency_domain;
  throw std::invalid_argument("filter application: unknown '" + name +
                              "' (expected causal, zero-phase or frequency-domain)");
}

const char* to_string(FilterApplication a) noexcept {
  switch (a) {
    case FilterApplication::causal: return "causal";
    case FilterApplication::zero_phase: return "zero-phase";
    case FilterApplication::frequency_domain: return "frequency-domain";
  }
  return "?";
}

namespace {
bool is_iir(FilterFamily f) {
  return f == FilterFamily::butterworth || f == FilterFamily::chebyshev1;
}
}  // namespace

double frequency_domain_gain(const OfflineFilterSpec& spec, const Sos* sos, double f_hz,
                             double sample_rate_hz) {
  switch (spec.family) {
    case FilterFamily::gaussian: {
      const double r = f_hz / spec.cutoff_hz;
      return std::exp(-0.5 * std::numbers::ln2 * r * r);
    }
    case FilterFamily::ideal: return f_hz <= spec.cutoff_hz ? 1.0 : 0.0;
    case FilterFamily::butterworth:
    case FilterFamily::chebyshev1:
      if (!sos) throw std::invalid_argument("frequency_domain_gain: IIR family needs its sos");
      return std::abs(frequency_response(*sos, f_hz, sample_rate_hz));
  }
  return 0.0;
}

OfflineFilter::OfflineFilter(const OfflineFilterSpec& spec, double sample_rate_hz)
    : spec_(spec), sample_rate_hz_(sample_rate_hz) {
  // The cut-off rules are the IIR design's; check them for every family.
  const FilterKind kind =
      spec.family == FilterFamily::chebyshev1 ? FilterKind::chebyshev1 : FilterKind::butterworth;
  const FilterSpec fs{kind, spec.order, spec.cutoff_hz, sample_rate_hz, spec.ripple_db};
  if (is_iir(spec.family)) {
    sos_ = design(fs);
  } else {
    validate(FilterSpec{FilterKind::butterworth, 1, spec.cutoff_hz, sample_rate_hz, 0.5});
    if (spec.application != FilterApplication::frequency_domain) {
      throw std::invalid_argument(std::string("filter ") + to_string(spec.family) +
                                  " exists only as frequency-domain, not " +
                                  to_string(spec.application));
    }
  }
}

std::vector<double> OfflineFilter::apply(std::span<const double> x) const {
  if (x.size() < 2) {
    throw std::invalid_argument("OfflineFilter: series of " + std::to_string(x.size()) +
                                " samples, need >= 2");
  }
  if (spec_.application == FilterApplication::causal) return sosfilt_steady(sos_, x);
  if (spec_.application == FilterApplication::zero_phase) return sosfiltfilt(sos_, x);

  const std::size_t len = x.size();
  const std::size_t pad = len - 1;
  std::vector<double> ext;
  ext.reserve(len + 2 * pad);
  for (std::size_t i = pad; i >= 1; --i) ext.push_back(2.0 * x[0] - x[i]);
  ext.insert(ext.end(), x.begin(), x.end());
  for (std::size_t i = 0; i < pad; ++i) ext.push_back(2.0 * x[len - 1] - x[len - 2 - i]);
  std::size_t n = 2;
  while (n < ext.size()) n *= 2;

  RealFft fwd(n);
  auto in = fwd.input();
  std::fill(in.begin(), in.end(), 0.0);
  std::copy(ext.begin(), ext.end(), in.begin());
  fwd.execute();
  InverseRealFft inv(n);
  auto spec_in = inv.input();
  const auto out = fwd.output();
  const double df = sample_rate_hz_ / double(n);
  for (std::size_t m = 0; m < out.size(); ++m) {
    spec_in[m] = out[m] * frequency_domain_gain(spec_, &sos_, double(m) * df, sample_rate_hz_);
  }
  inv.execute();
  const auto y = inv.output();
  std::vector<double> result(len);
  for (std::size_t i = 0; i < len; ++i) result[i] = y[pad + i] / double(n);
  return result;
}

}  // namespace kinespec::dsp
