#pragma once
/// \file optimize.hpp
/// Nelder-Mead minimisation in a box, for the study's search of real-valued weights k1, k2.

#include <Eigen/Core>
#include <functional>

namespace kinespec::dsp {

struct MinimizeResult {
  Eigen::VectorXd x;
  double value = 0;
  int evaluations = 0;
  bool converged = false;
};

/// Minimises f over the box [lo, hi] (points outside are clamped onto it) with the Nelder-Mead
/// simplex (reflection 1, expansion 2, contraction 0.5, shrink 0.5), starting from x0 with an
/// initial simplex of edge `step`. Stops when the simplex's values differ by less than `ftol`
/// and its points by less than `xtol`, or after `max_evals` evaluations. f must be defined on
/// the whole box; a NaN value counts as +infinity. Throws std::invalid_argument on mismatched
/// sizes or lo > hi.
[[nodiscard]] MinimizeResult minimize_nelder_mead(
    const std::function<double(const Eigen::VectorXd&)>& f, Eigen::VectorXd x0,
    const Eigen::VectorXd& lo, const Eigen::VectorXd& hi, double step = 0.5, double xtol = 1e-6,
    double ftol = 1e-10, int max_evals = 2000);

}  // namespace kinespec::dsp
