#include "optimize.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <stdexcept>
#include <vector>

namespace kinespec::dsp {

MinimizeResult minimize_nelder_mead(const std::function<double(const Eigen::VectorXd&)>& f,
                                    Eigen::VectorXd x0, const Eigen::VectorXd& lo,
                                    const Eigen::VectorXd& hi, double step, double xtol,
                                    double ftol, int max_evals) {
  const Eigen::Index n = x0.size();
  if (lo.size() != n || hi.size() != n || n == 0)
    throw std::invalid_argument("minimize: size mismatch");
  if ((lo.array() > hi.array()).any()) throw std::invalid_argument("minimize: lo > hi");
  MinimizeResult r;
  auto clamp = [&](Eigen::VectorXd x) { return Eigen::VectorXd(x.cwiseMax(lo).cwiseMin(hi)); };
  auto eval = [&](const Eigen::VectorXd& x) {
    ++r.evaluations;
    const double v = f(x);
    return std::isnan(v) ? std::numeric_limits<double>::infinity() : v;
  };
  std::vector<Eigen::VectorXd> p(std::size_t(n + 1), clamp(x0));
  std::vector<double> v(std::size_t(n + 1));
  for (Eigen::Index i = 0; i < n; ++i) {
    Eigen::VectorXd x = p[0];
    x[i] += (x[i] + step <= hi[i]) ? step : -step;  // stay inside the box
    p[std::size_t(i + 1)] = clamp(x);
  }
  for (std::size_t i = 0; i < p.size(); ++i) v[i] = eval(p[i]);
  std::vector<std::size_t> order(p.size());
  while (r.evaluations < max_evals) {
    std::iota(order.begin(), order.end(), 0);
    std::sort(order.begin(), order.end(),
              [&](std::size_t a, std::size_t b) { return v[a] < v[b]; });
    const std::size_t best = order.front(), worst = order.back(), second = order[order.size() - 2];
    double spread_x = 0;
    for (const auto& q : p) spread_x = std::max(spread_x, (q - p[best]).cwiseAbs().maxCoeff());
    if (std::abs(v[worst] - v[best]) < ftol && spread_x < xtol) {
      r.converged = true;
      break;
    }
    Eigen::VectorXd c = Eigen::VectorXd::Zero(n);
    for (std::size_t i = 0; i < p.size(); ++i)
      if (i != worst) c += p[i];
    c /= double(n);
    const Eigen::VectorXd xr = clamp(c + (c - p[worst]));
    const double vr = eval(xr);
    if (vr < v[best]) {
      const Eigen::VectorXd xe = clamp(c + 2.0 * (c - p[worst]));
      const double ve = eval(xe);
      if (ve < vr) {
        p[worst] = xe;
        v[worst] = ve;
      } else {
        p[worst] = xr;
        v[worst] = vr;
      }
    } else if (vr < v[second]) {
      p[worst] = xr;
      v[worst] = vr;
    } else {
      const bool outside = vr < v[worst];
      const Eigen::VectorXd xc =
          outside ? clamp(c + 0.5 * (xr - c)) : clamp(c + 0.5 * (p[worst] - c));
      const double vc = eval(xc);
      if (vc < std::min(vr, v[worst])) {
        p[worst] = xc;
        v[worst] = vc;
      } else {
        for (std::size_t i = 0; i < p.size(); ++i) {
          if (i == best) continue;
          p[i] = clamp(p[best] + 0.5 * (p[i] - p[best]));
          v[i] = eval(p[i]);
        }
      }
    }
  }
  const auto b = std::size_t(std::min_element(v.begin(), v.end()) - v.begin());
  r.x = p[b];
  r.value = v[b];
  return r;
}

}  // namespace kinespec::dsp
