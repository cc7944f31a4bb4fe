#include "label_smoother.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace kinespec::dsp {

void SmoothingSpec::validate() const {
  if (!(time_constant_s >= 0 && time_constant_s <= 600))
    throw std::invalid_argument("smoothing time constant = " + std::to_string(time_constant_s) +
                                " s is outside [0, 600]");
  if (!(lead >= 0 && lead < 1))
    throw std::invalid_argument("smoothing lead = " + std::to_string(lead) + " is outside [0, 1)");
  if (!(hold_s >= 0 && hold_s <= 600))
    throw std::invalid_argument("smoothing hold = " + std::to_string(hold_s) +
                                " s is outside [0, 600]");
}

double SmoothingSpec::switch_delay_s() const noexcept {
  return time_constant_s * std::log(2.0 / (1.0 - lead)) + hold_s;
}

LabelSmoother::LabelSmoother(std::size_t classes, const SmoothingSpec& spec, double dt_s)
    : evidence_(classes, 0.0), lead_(spec.lead), hold_s_(spec.hold_s), dt_s_(dt_s) {
  spec.validate();
  if (classes == 0) throw std::invalid_argument("LabelSmoother: no classes");
  if (!(dt_s > 0) || !std::isfinite(dt_s))
    throw std::invalid_argument("LabelSmoother: dt_s = " + std::to_string(dt_s) + " must be > 0");
  alpha_ = spec.time_constant_s > 0 ? 1.0 - std::exp(-dt_s / spec.time_constant_s) : 1.0;
}

void LabelSmoother::reset() noexcept {
  label_ = challenger_ = -1;
  leading_s_ = 0;
}

int LabelSmoother::push(std::span<const double> p, bool supersedes) noexcept {
  const std::size_t n = evidence_.size();
  if (label_ < 0) {
    std::copy(p.begin(), p.begin() + std::ptrdiff_t(n), evidence_.begin());
    label_ = int(std::max_element(evidence_.begin(), evidence_.end()) - evidence_.begin());
    challenger_ = -1;
    leading_s_ = 0;
    weight_ = alpha_;
    return label_;
  }
  if (supersedes) weight_ = 0;  // then a = 1: e = p
  weight_ += alpha_ * (1 - weight_);
  const double a = alpha_ / weight_;
  for (std::size_t c = 0; c < n; ++c) evidence_[c] += a * (p[c] - evidence_[c]);
  const int top = int(std::max_element(evidence_.begin(), evidence_.end()) - evidence_.begin());
  if (top != label_ && evidence_[std::size_t(top)] - evidence_[std::size_t(label_)] >= lead_) {
    if (top != challenger_) {
      challenger_ = top;
      leading_s_ = 0;
    } else {
      leading_s_ += dt_s_;
    }
    if (leading_s_ + 1e-9 >= hold_s_) {
      label_ = top;
      challenger_ = -1;
      leading_s_ = 0;
    }
  } else {
    challenger_ = -1;
    leading_s_ = 0;
  }
  return label_;
}

int LabelSmoother::runner_up() const noexcept {
  if (label_ < 0) return -1;
  int best = -1;
  for (std::size_t c = 0; c < evidence_.size(); ++c) {
    if (int(c) == label_) continue;
    if (best < 0 || evidence_[c] > evidence_[std::size_t(best)]) best = int(c);
  }
  return best;
}

}  // namespace kinespec::dsp
