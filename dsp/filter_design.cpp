#include "filter_design.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <sstream>
#include <stdexcept>

namespace kinespec::dsp {
namespace {

using cplx = std::complex<double>;

[[noreturn]] void bad(const std::string& what) { throw std::invalid_argument(what); }

/// Analog prototype with cut-off 1 rad/s: poles and gain (no finite zeros).
struct Prototype {
  std::vector<cplx> poles;
  double gain = 1.0;
};

// Butterworth: p_m = -exp(j pi m / (2N)), m = -N+1, -N+3, ..., N-1; unit gain.
Prototype butterworth_prototype(int n) {
  Prototype pr;
  for (int m = -n + 1; m <= n - 1; m += 2) {
    pr.poles.push_back(-std::exp(cplx(0.0, std::numbers::pi * m / (2.0 * n))));
  }
  return pr;
}

// Chebyshev I: eps = sqrt(10^(rp/10) - 1), mu = asinh(1/eps)/N,
// p_m = -sinh(mu + j pi m / (2N)); gain = prod(-p), divided by sqrt(1 + eps^2) for even N so the
// pass band peaks at 1 (the ripple lies below 1).
Prototype chebyshev1_prototype(int n, double ripple_db) {
  const double eps = std::sqrt(std::pow(10.0, 0.1 * ripple_db) - 1.0);
  const double mu = std::asinh(1.0 / eps) / n;
  Prototype pr;
  cplx prod = 1.0;
  for (int m = -n + 1; m <= n - 1; m += 2) {
    const cplx p = -std::sinh(cplx(mu, std::numbers::pi * m / (2.0 * n)));
    pr.poles.push_back(p);
    prod *= -p;
  }
  pr.gain = prod.real();
  if (n % 2 == 0) pr.gain /= std::sqrt(1.0 + eps * eps);
  return pr;
}

std::string num(double v) {
  std::ostringstream os;
  os.precision(10);
  os << v;
  return os.str();
}

}  // namespace

FilterKind parse_filter_kind(const std::string& name) {
  if (name == "butterworth" || name == "butter") return FilterKind::butterworth;
  if (name == "chebyshev1" || name == "cheby1") return FilterKind::chebyshev1;
  bad("filter: unknown kind '" + name + "' (expected butterworth or chebyshev1)");
}

const char* to_string(FilterKind kind) noexcept {
  return kind == FilterKind::butterworth ? "butterworth" : "chebyshev1";
}

void validate(const FilterSpec& s) {
  if (s.order < 1 || s.order > 10) bad("order = " + std::to_string(s.order) + " is outside 1..10");
  if (!std::isfinite(s.sample_rate_hz) || s.sample_rate_hz <= 0)
    bad("sample_rate_hz = " + num(s.sample_rate_hz) + " must be finite and > 0");
  if (!std::isfinite(s.cutoff_hz) || s.cutoff_hz <= 0)
    bad("cutoff_hz = " + num(s.cutoff_hz) + " must be finite and > 0");
  if (s.cutoff_hz >= s.sample_rate_hz / 2)
    bad("cutoff_hz = " + num(s.cutoff_hz) + " must be below Nyquist (" + num(s.sample_rate_hz / 2) +
        " Hz at sample_rate_hz = " + num(s.sample_rate_hz) + ")");
  if (s.kind == FilterKind::chebyshev1 &&
      (!std::isfinite(s.ripple_db) || s.ripple_db <= 0 || s.ripple_db > 40))
    bad("ripple_db = " + num(s.ripple_db) + " is outside (0, 40]");
}

Sos design(const FilterSpec& spec) {
  validate(spec);
  const Prototype pr = spec.kind == FilterKind::butterworth
                           ? butterworth_prototype(spec.order)
                           : chebyshev1_prototype(spec.order, spec.ripple_db);

  // Pre-warp: the analog cut-off that the bilinear transform maps onto cutoff_hz. With the
  // bilinear transform s = 2 fs (z-1)/(z+1), a prototype pole p scaled by w_a = 2 fs tan(pi fc/fs)
  // lands at z = (1 + t p) / (1 - t p) with t = tan(pi fc / fs). Every zero lands at z = -1.
  const double t = std::tan(std::numbers::pi * spec.cutoff_hz / spec.sample_rate_hz);
  std::vector<cplx> zp;
  cplx denom = 1.0;
  for (const cplx& p : pr.poles) {
    zp.push_back((1.0 + t * p) / (1.0 - t * p));
    denom *= (1.0 - t * p);
  }
  // Gain: k * t^N / prod(1 - t p), the bilinear transform's gain for N zeros at -1.
  const double gain = pr.gain * std::pow(t, spec.order) / denom.real();

  // Sections: one per conjugate pair (take the member with Im > 0) and one first-order section
  // for the real pole of an odd order. Ordered farthest-from-unit-circle first (scipy's order).
  struct Sec {
    cplx pole;
    bool real;
  };
  std::vector<Sec> secs;
  for (const cplx& p : zp) {
    if (std::abs(p.imag()) <= 1e-14 * std::abs(p)) {
      secs.push_back({cplx(p.real(), 0.0), true});
    } else if (p.imag() > 0) {
      secs.push_back({p, false});
    }
  }
  std::stable_sort(secs.begin(), secs.end(), [](const Sec& a, const Sec& b) {
    return std::abs(1.0 - std::abs(a.pole)) > std::abs(1.0 - std::abs(b.pole));
  });

  Sos sos;
  for (const Sec& s : secs) {
    Biquad q;
    if (s.real) {
      q = {1.0, 1.0, 0.0, -s.pole.real(), 0.0};
    } else {
      q = {1.0, 2.0, 1.0, -2.0 * s.pole.real(), std::norm(s.pole)};
    }
    sos.sections.push_back(q);
  }
  Biquad& first = sos.sections.front();
  first.b0 *= gain;
  first.b1 *= gain;
  first.b2 *= gain;
  return sos;
}

std::complex<double> frequency_response(const Sos& sos, double f_hz,
                                        double sample_rate_hz) noexcept {
  const double w = 2.0 * std::numbers::pi * f_hz / sample_rate_hz;
  const cplx z1 = std::polar(1.0, -w);
  const cplx z2 = z1 * z1;
  cplx h = 1.0;
  for (const Biquad& q : sos.sections) {
    h *= (q.b0 + q.b1 * z1 + q.b2 * z2) / (1.0 + q.a1 * z1 + q.a2 * z2);
  }
  return h;
}

double dc_gain(const Sos& sos) noexcept {
  double g = 1.0;
  for (const Biquad& q : sos.sections) g *= (q.b0 + q.b1 + q.b2) / (1.0 + q.a1 + q.a2);
  return g;
}

}  // namespace kinespec::dsp
