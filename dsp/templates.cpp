#include "templates.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace kinespec::dsp {

namespace {

constexpr double kMinCosine = 0.01;  // a correction factor is at most 100

/// v scaled to unit length, or left 0s if it has none.
void normalise(std::vector<double>& v) {
  double n = 0;
  for (double x : v) n += x * x;
  n = std::sqrt(n);
  if (n > 1e-12)
    for (double& x : v) x /= n;
  else
    std::fill(v.begin(), v.end(), 0.0);
}

double dot(std::span<const double> a, std::span<const double> b) {
  double s = 0;
  for (std::size_t i = 0; i < a.size(); ++i) s += a[i] * b[i];
  return s;
}

/// splitmix64: the same draws on every platform (std's distributions are not).
struct Draws {
  std::uint64_t state;
  std::uint64_t next() {
    std::uint64_t z = (state += 0x9E3779B97F4A7C15ULL);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
    return z ^ (z >> 31);
  }
  double uniform(double lo, double hi) { return lo + (hi - lo) * double(next() >> 11) * 0x1p-53; }
  std::size_t below(std::size_t n) { return std::size_t(next() % n); }
};

/// Places along a path, as fractions, for a random resampling: a start in [0, 0.1], an end in
/// [0.9, 1] (a stream's candidate is never cut exactly where the example was) and spacings
/// drawn within a factor of 3 of each other (the course's pace changes along it).
std::vector<double> random_places(std::size_t points, Draws& d) {
  std::vector<double> at(points);
  double sum = 0;
  for (std::size_t i = 1; i < points; ++i) at[i] = sum += d.uniform(0.5, 1.5);
  const double start = d.uniform(0.0, 0.1), end = d.uniform(0.9, 1.0);
  for (auto& a : at) a = start + (end - start) * a / sum;
  return at;
}

/// 2 or 3 pieces (a third to two thirds of each) of examples of other movements than `cls`, one
/// after the other; of `cls`'s own examples reversed if there is no other movement.
std::vector<double> splice(const std::vector<TemplateExample>& examples, int cls, Draws& d) {
  std::vector<std::size_t> others;
  for (std::size_t i = 0; i < examples.size(); ++i)
    if (examples[i].cls != cls) others.push_back(i);
  const bool reversed = others.empty();
  if (reversed)
    for (std::size_t i = 0; i < examples.size(); ++i) others.push_back(i);
  std::vector<double> out;
  const std::size_t pieces = 2 + d.below(2);
  for (std::size_t p = 0; p < pieces; ++p) {
    const auto& e = examples[others[d.below(others.size())]];
    const std::size_t rows = e.rows();
    const std::size_t len = std::max<std::size_t>(1, std::size_t(d.uniform(1.0 / 3, 2.0 / 3) * rows));
    const std::size_t from = d.below(rows - len + 1);
    for (std::size_t r = 0; r < len; ++r) {
      const std::size_t row = reversed ? from + len - 1 - r : from + r;
      out.insert(out.end(), e.frames.begin() + std::ptrdiff_t(row * e.dims),
                 e.frames.begin() + std::ptrdiff_t((row + 1) * e.dims));
    }
  }
  return out;
}

}  // namespace

namespace {

/// The path's length up to each of `rows` frames (0 at the first).
std::vector<double> path_lengths(std::span<const double> frames, std::size_t dims,
                                 std::size_t rows) {
  std::vector<double> cum(rows, 0.0);
  for (std::size_t r = 1; r < rows; ++r) {
    double s = 0;
    for (std::size_t k = 0; k < dims; ++k) {
      const double dv = frames[r * dims + k] - frames[(r - 1) * dims + k];
      s += dv * dv;
    }
    cum[r] = cum[r - 1] + std::sqrt(s);
  }
  return cum;
}

/// resample_path with the path's lengths `cum` (path_lengths) already known.
std::vector<double> resample_along(std::span<const double> frames, std::size_t dims,
                                   const std::vector<double>& cum, std::size_t points,
                                   std::span<const double> at) {
  const std::size_t rows = cum.size();
  std::vector<double> out(points * dims);
  const double total = cum.back();
  std::size_t r = 0;
  for (std::size_t i = 0; i < points; ++i) {
    const double f = at.empty() ? double(i) / double(points - 1) : at[i];
    const double want = std::clamp(f, 0.0, 1.0) * total;
    while (r + 1 < rows - 1 && cum[r + 1] < want) ++r;
    const std::size_t r1 = std::min(r + 1, rows - 1);
    const double span = cum[r1] - cum[r];
    const double t = span > 0 ? std::clamp((want - cum[r]) / span, 0.0, 1.0) : 0.0;
    for (std::size_t k = 0; k < dims; ++k)
      out[i * dims + k] = (1 - t) * frames[r * dims + k] + t * frames[r1 * dims + k];
  }
  return out;
}

std::size_t rows_of(std::span<const double> frames, std::size_t dims, std::size_t points) {
  const std::size_t rows = dims ? frames.size() / dims : 0;
  if (rows == 0 || points < 2) throw std::invalid_argument("resample_path: no frames or < 2 points");
  return rows;
}

}  // namespace

std::vector<double> resample_path(std::span<const double> frames, std::size_t dims,
                                  std::size_t points, std::span<const double> at) {
  const std::size_t rows = rows_of(frames, dims, points);
  return resample_along(frames, dims, path_lengths(frames, dims, rows), points, at);
}

Course make_course(std::span<const double> frames, std::size_t dims, const TemplateSpec& spec,
                   std::span<const double> at) {
  if (spec.points < 3) throw std::invalid_argument("templates: at least 3 points");
  const auto cum = path_lengths(frames, dims, rows_of(frames, dims, spec.points));
  const auto p = resample_along(frames, dims, cum, spec.points, at);
  Course c;
  c.length = cum.back();
  const std::size_t m = spec.points - 1;
  c.steps.resize(m * dims);
  c.travel.assign(dims, 0.0);
  std::vector<double> lo(p.begin(), p.begin() + std::ptrdiff_t(dims)), hi = lo;
  for (std::size_t i = 0; i < m; ++i) {
    double* step = c.steps.data() + i * dims;
    double norm = 0;
    for (std::size_t k = 0; k < dims; ++k) {
      step[k] = p[(i + 1) * dims + k] - p[i * dims + k];
      norm += step[k] * step[k];
      c.travel[k] += std::abs(step[k]);
      lo[k] = std::min(lo[k], p[(i + 1) * dims + k]);
      hi[k] = std::max(hi[k], p[(i + 1) * dims + k]);
    }
    norm = std::sqrt(norm);  // the unit step (a zero row where the path stops)
    for (std::size_t k = 0; k < dims; ++k) step[k] = norm > 1e-12 ? step[k] / norm : 0.0;
  }
  c.extent.resize(dims);
  for (std::size_t k = 0; k < dims; ++k) c.extent[k] = hi[k] - lo[k];
  normalise(c.travel);
  normalise(c.extent);
  return c;
}

double dtw_cost(const Course& a, const Course& b, std::size_t dims, const TemplateSpec& spec,
                std::vector<double>& scratch) {
  const std::size_t m = spec.points - 1;
  const std::size_t w = std::size_t(std::ceil(spec.band * double(spec.points)));
  constexpr double inf = std::numeric_limits<double>::infinity();
  scratch.assign(m * m, inf);
  for (std::size_t i = 0; i < m; ++i) {
    const std::size_t j0 = i > w ? i - w : 0, j1 = std::min(m - 1, i + w);
    const std::span<const double> ai(a.steps.data() + i * dims, dims);
    for (std::size_t j = j0; j <= j1; ++j) {
      const double cost = 1.0 - dot(ai, {b.steps.data() + j * dims, dims});
      double best = i == 0 && j == 0 ? 0.0 : inf;
      if (i > 0) best = std::min(best, scratch[(i - 1) * m + j]);
      if (j > 0) best = std::min(best, scratch[i * m + j - 1]);
      if (i > 0 && j > 0) best = std::min(best, scratch[(i - 1) * m + j - 1]);
      scratch[i * m + j] = cost + best;
    }
  }
  return scratch[m * m - 1];
}

double course_score(const Course& candidate, const Course& tmpl, std::size_t dims,
                    const TemplateSpec& spec, std::vector<double>& scratch) {
  const double cf_travel = 1.0 / std::max(kMinCosine, dot(candidate.travel, tmpl.travel));
  const double cf_extent = 1.0 / std::max(kMinCosine, dot(candidate.extent, tmpl.extent));
  return dtw_cost(candidate, tmpl, dims, spec, scratch) * cf_travel * cf_extent;
}

TemplateSet::Match TemplateSet::match(const Course& candidate, std::vector<double>& scratch) const {
  Match m;
  double best = std::numeric_limits<double>::infinity();
  for (std::size_t t = 0; t < templates.size(); ++t) {
    const double s = course_score(candidate, templates[t].course, dims, spec, scratch);
    if (s < best) {
      best = s;
      m.tmpl = int(t);
    }
  }
  m.score = best;
  if (m.tmpl >= 0 && best <= templates[std::size_t(m.tmpl)].threshold) {
    m.cls = templates[std::size_t(m.tmpl)].cls;
    m.margin = templates[std::size_t(m.tmpl)].threshold - best;
  } else {
    m.tmpl = -1;
  }
  return m;
}

double best_f1_threshold(std::vector<double> positives, std::vector<double> negatives) {
  if (negatives.empty()) return std::numeric_limits<double>::infinity();
  std::sort(positives.begin(), positives.end());
  std::sort(negatives.begin(), negatives.end());
  if (positives.empty()) return negatives.front() - 1;
  // candidates: every positive's score (F1 only rises at a positive)
  double best_f1 = -1, best_t = positives.front();
  for (std::size_t k = 0; k < positives.size(); ++k) {
    const double t = positives[k];
    if (k + 1 < positives.size() && positives[k + 1] == t) continue;
    const double tp = double(k + 1);
    const double fp = double(std::upper_bound(negatives.begin(), negatives.end(), t) - negatives.begin());
    const double fn = double(positives.size()) - tp;
    const double f1 = 2 * tp / (2 * tp + fp + fn);
    if (f1 > best_f1) {
      best_f1 = f1;
      // halfway to the next score of either set above t
      double next = std::numeric_limits<double>::infinity();
      if (k + 1 < positives.size()) next = positives[k + 1];
      const auto n = std::upper_bound(negatives.begin(), negatives.end(), t);
      if (n != negatives.end()) next = std::min(next, *n);
      best_t = std::isfinite(next) ? 0.5 * (t + next) : t * 1.1 + 1e-9;
    }
  }
  return best_t;
}

TemplateSet train_templates(const std::vector<TemplateExample>& examples, const TemplateSpec& spec,
                            std::size_t synthetic, std::size_t negatives, std::uint64_t seed) {
  TemplateSet set;
  set.spec = spec;
  if (examples.empty()) return set;
  set.dims = examples.front().dims;
  for (const auto& e : examples)
    if (e.dims != set.dims || e.dims == 0 || e.rows() == 0 || e.frames.size() % e.dims)
      throw std::invalid_argument("templates: an example without frames, or of other dims");
  for (const auto& e : examples)
    set.templates.push_back({e.cls, make_course(e.frames, e.dims, spec), 0, e.rows()});
  std::vector<double> scratch;
  Draws d{seed};
  for (std::size_t t = 0; t < examples.size(); ++t) {
    const auto& tmpl = set.templates[t].course;
    std::vector<double> pos, neg;
    for (std::size_t o = 0; o < examples.size(); ++o)
      if (o != t && examples[o].cls == examples[t].cls)
        pos.push_back(course_score(set.templates[o].course, tmpl, set.dims, spec, scratch));
    for (std::size_t k = 0; k < synthetic; ++k) {
      const auto at = random_places(spec.points, d);
      pos.push_back(course_score(make_course(examples[t].frames, set.dims, spec, at), tmpl,
                                 set.dims, spec, scratch));
    }
    for (std::size_t k = 0; k < negatives; ++k) {
      const auto frames = splice(examples, examples[t].cls, d);
      neg.push_back(course_score(make_course(frames, set.dims, spec), tmpl, set.dims, spec, scratch));
    }
    set.templates[t].threshold = best_f1_threshold(pos, neg);
  }
  return set;
}

}  // namespace kinespec::dsp
