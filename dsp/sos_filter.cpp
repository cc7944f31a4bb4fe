#include "sos_filter.hpp"

#include <algorithm>
#include <cassert>
#include <stdexcept>

#include "simd.hpp"

namespace kinespec::dsp {
namespace {
// One section over every channel (x may be y: the previous section's output). The channels are
// independent, so the loop takes 8, 4 or 2 at a time: built for AVX-512, AVX2 and baseline
// x86-64, picked at load time (a frame filters 48 coordinates through each section).
KINESPEC_CLONES void filter_section(const Biquad q, const double* x, double* y,
                                    double* __restrict z1, double* __restrict z2,
                                    std::size_t n) noexcept {
  for (std::size_t c = 0; c < n; ++c) {
    const double xc = x[c];
    const double yc = q.b0 * xc + z1[c];
    z1[c] = q.b1 * xc - q.a1 * yc + z2[c];
    z2[c] = q.b2 * xc - q.a2 * yc;
    y[c] = yc;
  }
}
}  // namespace

SosFilterBank::SosFilterBank(Sos sos, std::size_t channels)
    : sos_(std::move(sos)), channels_(channels) {
  if (channels_ == 0) throw std::invalid_argument("SosFilterBank: channels = 0, need >= 1");
  if (sos_.sections.empty()) throw std::invalid_argument("SosFilterBank: sos has no section");
  const std::size_t ns = sos_.sections.size();
  zi1_.resize(ns);
  zi2_.resize(ns);
  // Steady state of a section for constant input u: y = G u with G = sum(b)/sum(a);
  // z1 = y - b0 u, z2 = b2 u - a2 y. Section s sees u = (product of earlier gains) * x0.
  double scale = 1.0;
  for (std::size_t s = 0; s < ns; ++s) {
    const Biquad& q = sos_.sections[s];
    const double g = (q.b0 + q.b1 + q.b2) / (1.0 + q.a1 + q.a2);
    zi1_[s] = scale * (g - q.b0);
    zi2_[s] = scale * (q.b2 - q.a2 * g);
    scale *= g;
  }
  z1_.assign(ns * channels_, 0.0);
  z2_.assign(ns * channels_, 0.0);
}

void SosFilterBank::prime(std::span<const double> x0) noexcept {
  const std::size_t ns = sos_.sections.size();
  for (std::size_t s = 0; s < ns; ++s) {
    double* z1 = z1_.data() + s * channels_;
    double* z2 = z2_.data() + s * channels_;
    for (std::size_t c = 0; c < channels_; ++c) {
      z1[c] = zi1_[s] * x0[c];
      z2[c] = zi2_[s] * x0[c];
    }
  }
  primed_ = true;
}

void SosFilterBank::process(std::span<const double> in, std::span<double> out) noexcept {
  assert(in.size() == channels_ && out.size() == channels_);
  if (!primed_) prime(in);
  const std::size_t n = channels_;
  const double* x = in.data();
  double* y = out.data();
  for (std::size_t s = 0; s < sos_.sections.size(); ++s) {
    filter_section(sos_.sections[s], x, y, z1_.data() + s * n, z2_.data() + s * n, n);
    x = y;  // after the first section the input is the previous section's output, in y
  }
}

std::vector<double> sosfilt_steady(const Sos& sos, std::span<const double> x) {
  std::vector<double> y(x.size());
  if (x.empty()) return y;
  SosFilterBank bank(sos, 1);
  for (std::size_t i = 0; i < x.size(); ++i) bank.process(x.subspan(i, 1), std::span(&y[i], 1));
  return y;
}

std::vector<double> sosfiltfilt(const Sos& sos, std::span<const double> x) {
  if (x.size() < 2) {
    throw std::invalid_argument("sosfiltfilt: series has " + std::to_string(x.size()) +
                                " samples, need >= 2");
  }
  const auto ns = static_cast<std::ptrdiff_t>(sos.sections.size());
  const auto zb2 = std::count_if(sos.sections.begin(), sos.sections.end(),
                                 [](const Biquad& q) { return q.b2 == 0.0; });
  const auto za2 = std::count_if(sos.sections.begin(), sos.sections.end(),
                                 [](const Biquad& q) { return q.a2 == 0.0; });
  const std::ptrdiff_t ntaps = 2 * ns + 1 - std::min(zb2, za2);
  const auto len = static_cast<std::ptrdiff_t>(x.size());
  const std::ptrdiff_t pad = std::min<std::ptrdiff_t>(3 * ntaps, len - 1);

  // Odd extension: 2 x[0] - x[pad..1], x, 2 x[L-1] - x[L-2..L-1-pad].
  std::vector<double> ext;
  ext.reserve(static_cast<std::size_t>(len + 2 * pad));
  for (std::ptrdiff_t i = pad; i >= 1; --i) ext.push_back(2.0 * x[0] - x[i]);
  ext.insert(ext.end(), x.begin(), x.end());
  for (std::ptrdiff_t i = len - 2; i >= len - 1 - pad; --i) ext.push_back(2.0 * x[len - 1] - x[i]);

  std::vector<double> fwd = sosfilt_steady(sos, ext);
  std::reverse(fwd.begin(), fwd.end());
  std::vector<double> bwd = sosfilt_steady(sos, fwd);
  std::reverse(bwd.begin(), bwd.end());
  return {bwd.begin() + pad, bwd.begin() + pad + len};
}

}  // namespace kinespec::dsp
