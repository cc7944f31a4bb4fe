#pragma once
/// \file label_smoother.hpp
/// Temporal smoothing of per-window labels, so that a published label does not flicker.
///
/// Evidence per class e (the categories, then 'still' and 'unknown') is an exponential moving
/// average of the class probabilities p of the windows since the last reset, time constant tau,
/// each window weighed as the average weighs it and the weights summing to 1:
///     e_n = sum_{i=1..n} a (1 - a)^(n - i) p_i / (1 - (1 - a)^n),   a = 1 - exp(-dt / tau),
/// dt the time between updates; in steps, w <- w + a (1 - w), e <- e + (a / w) (p - e). While
/// n << 1 / a it is the mean of the windows so far, later the plain average. (An average that
/// starts at the first window, e_1 = p_1 and then e <- e + a (p - e), counts that window as 1 / a
/// windows, 30 at 30 Hz: the stream's emptiest window, the least often right, held the label for
/// a second. On bandai-1's 2-5 s clips the few-shot clip majority rose 0.006 with the change
/// alone, 0.014 with travel_pace (docs/teaching.md); CMU's leave-one-take-
/// out is the same to 0.1%.)
/// A window that holds every frame of the one before it (the window still filling after a
/// reset: push(p, true)) replaces the evidence, e = p, and counts as the first window: averaging
/// such nested windows would count a stream's first frames once per window, its least telling
/// ones (the movement not yet under way) the most. On bandai-1's 2-5 s clips, labelled from half
/// a window on, the few-shot clip majority rose 0.017 (seeds 0-7) and 0.010 (8-23) with it, for
/// 3.05 -> 3.59 label changes a minute on clips that are mostly start; CMU's leave-one-take-out
/// 91.1 -> 91.0% balanced, 1.55 -> 1.63 changes a minute (docs/teaching.md, "Teaching from a few
/// examples").
/// The first window after a reset sets the label to argmax p. Afterwards the label changes to the
/// class j with the most evidence only once e_j - e_label >= lead has held for hold_s without a
/// break (hysteresis). For a clean switch (p jumps from one class to another and stays) long
/// after a reset the smoothed label follows after tau ln(2 / (1 - lead)) + hold_s: 1.22 s with
/// the defaults (tau 1 s, lead 0.2, hold 0.3 s); within the first tau after a reset, sooner.

#include <cstddef>
#include <span>
#include <vector>

namespace kinespec::dsp {

struct SmoothingSpec {
  double time_constant_s = 1.0;  ///< tau > 0 (0 disables smoothing: the label is argmax p)
  double lead = 0.2;             ///< in [0, 1)
  double hold_s = 0.3;           ///< >= 0
  /// Throws std::invalid_argument naming the parameter.
  void validate() const;
  /// The delay of a clean switch (file comment), in seconds.
  [[nodiscard]] double switch_delay_s() const noexcept;
};

/// One stream's smoothing state. A plain value owned by the stream; push() never allocates.
class LabelSmoother {
 public:
  LabelSmoother() = default;
  /// `classes` >= 1; `dt_s` the time between two updates (> 0). Throws std::invalid_argument.
  LabelSmoother(std::size_t classes, const SmoothingSpec& spec, double dt_s);

  /// One window's class probabilities (size classes(), sum 1). Returns the smoothed class.
  /// `supersedes`: the window holds every frame of the one before (it is still filling): its
  /// probabilities replace the evidence instead of joining the average (file comment).
  int push(std::span<const double> p, bool supersedes = false) noexcept;
  /// Forgets all evidence (the next push starts afresh).
  void reset() noexcept;

  [[nodiscard]] std::size_t classes() const noexcept { return evidence_.size(); }
  [[nodiscard]] int label() const noexcept { return label_; }
  /// The class with the most evidence other than label() (-1 with one class or after reset).
  [[nodiscard]] int runner_up() const noexcept;
  [[nodiscard]] std::span<const double> evidence() const noexcept { return evidence_; }

 private:
  std::vector<double> evidence_;
  double alpha_ = 1.0, lead_ = 0.0, hold_s_ = 0.0, dt_s_ = 0.0;
  double weight_ = 0.0;     // w: 1 - (1 - a)^n after n windows since the reset
  double leading_s_ = 0.0;  // how long the current challenger has led by `lead`
  int label_ = -1, challenger_ = -1;
};

}  // namespace kinespec::dsp
