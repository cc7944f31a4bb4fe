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
    case FilterFamily::gaussian:
      return "gaussian";
    case FilterFamily::ideal:
      return "ideal";
    case FilterFamily::butterworth:
      return "butterworth";
    case FilterFamily::chebyshev1:
      return "chebyshev1";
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
    case FilterApplication::causal:
      return "causal";
    case FilterApplication::zero_phase:
      return "zero-phase";
    case FilterApplication::frequency_domain:
      return "frequency-domain";
  }
  return "?";
}

bool is_iir(FilterFamily f) noexcept {
  return f == FilterFamily::butterworth || f == FilterFamily::chebyshev1;
}

double frequency_domain_gain(const OfflineFilterSpec& spec, const Sos* sos, double f_hz,
                             double sample_rate_hz) {
  switch (spec.family) {
    case FilterFamily::gaussian: {
      const double r = f_hz / spec.cutoff_hz;
      return std::exp(-0.5 * std::numbers::ln2 * r * r);
    }
    case FilterFamily::ideal:
      return f_hz <= spec.cutoff_hz ? 1.0 : 0.0;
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
  return apply_columns(x, 1);
}

std::vector<double> OfflineFilter::apply_columns(std::span<const double> frames,
                                                 std::size_t channels) const {
  if (channels == 0 || frames.size() % channels != 0)
    throw std::invalid_argument("OfflineFilter: values are not whole frames of " +
                                std::to_string(channels));
  const std::size_t len = frames.size() / channels;
  if (len < 2) {
    throw std::invalid_argument("OfflineFilter: series of " + std::to_string(len) +
                                " samples, need >= 2");
  }
  std::vector<double> out(frames.size()), x(len);
  auto column = [&](std::size_t c) {
    for (std::size_t n = 0; n < len; ++n) x[n] = frames[n * channels + c];
  };
  if (spec_.application != FilterApplication::frequency_domain) {
    for (std::size_t c = 0; c < channels; ++c) {
      column(c);
      const auto y = spec_.application == FilterApplication::causal ? sosfilt_steady(sos_, x)
                                                                    : sosfiltfilt(sos_, x);
      for (std::size_t n = 0; n < len; ++n) out[n * channels + c] = y[n];
    }
    return out;
  }
  return filter_frequency_domain_many(frames, channels, sample_rate_hz_, {spec_}).front();
}

std::vector<std::vector<double>> filter_frequency_domain_many(
    std::span<const double> frames, std::size_t channels, double rate,
    const std::vector<OfflineFilterSpec>& specs) {
  if (channels == 0 || frames.size() % channels != 0)
    throw std::invalid_argument("filter_frequency_domain_many: not whole frames");
  const std::size_t len = frames.size() / channels;
  if (len < 2) throw std::invalid_argument("filter_frequency_domain_many: fewer than 2 samples");
  std::vector<OfflineFilter> filters;
  for (const auto& s : specs) {
    if (s.application != FilterApplication::frequency_domain)
      throw std::invalid_argument(
          "filter_frequency_domain_many: every spec must be frequency-domain");
    filters.emplace_back(s, rate);
  }
  const std::size_t pad = len - 1;
  std::size_t n_fft = 2;
  while (n_fft < len + 2 * pad) n_fft *= 2;
  RealFft fwd(n_fft, false);
  InverseRealFft inv(n_fft);
  const double df = rate / double(n_fft);
  std::vector<std::vector<double>> gains(specs.size(), std::vector<double>(n_fft / 2 + 1));
  for (std::size_t k = 0; k < specs.size(); ++k) {
    // the filters validated the specs and designed the IIR cascades already
    for (std::size_t m = 0; m < gains[k].size(); ++m)
      gains[k][m] = frequency_domain_gain(specs[k], &filters[k].sos(), double(m) * df, rate);
  }
  std::vector<std::vector<double>> out(specs.size(), std::vector<double>(frames.size()));
  std::vector<std::complex<double>> spectrum(n_fft / 2 + 1);
  std::vector<double> x(len);
  for (std::size_t c = 0; c < channels; ++c) {
    for (std::size_t n = 0; n < len; ++n) x[n] = frames[n * channels + c];
    auto in = fwd.input();
    std::fill(in.begin(), in.end(), 0.0);
    std::size_t k = 0;
    for (std::size_t i = pad; i >= 1; --i) in[k++] = 2.0 * x[0] - x[i];
    for (std::size_t i = 0; i < len; ++i) in[k++] = x[i];
    for (std::size_t i = 0; i < pad; ++i) in[k++] = 2.0 * x[len - 1] - x[len - 2 - i];
    fwd.execute();
    std::copy(fwd.output().begin(), fwd.output().end(), spectrum.begin());
    for (std::size_t s = 0; s < specs.size(); ++s) {
      auto spec_in = inv.input();
      for (std::size_t m = 0; m < spectrum.size(); ++m) spec_in[m] = spectrum[m] * gains[s][m];
      inv.execute();
      const auto y = inv.output();
      for (std::size_t n = 0; n < len; ++n) out[s][n * channels + c] = y[pad + n] / double(n_fft);
    }
  }
  return out;
}

}  // namespace kinespec::dsp
