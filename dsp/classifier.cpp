#include "classifier.hpp"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <set>
#include <tuple>
#include <stdexcept>

namespace kinespec::dsp {

namespace {
[[noreturn]] void bad(const std::string& what) {
  throw std::invalid_argument("classifier: " + what);
}
}  // namespace

void EmbeddingClassifier::validate(std::size_t full_dims) const {
  const auto k = Eigen::Index(indices.size());
  const auto c = Eigen::Index(names.size());
  if (k == 0) bad("no embedding dimensions");
  if (c < 1) bad("no categories");
  for (int i : indices)
    if (i < 0 || std::size_t(i) >= full_dims)
      bad("embedding index " + std::to_string(i) + " is outside 0.." +
          std::to_string(full_dims - 1));
  if (mean.size() != k || scale.size() != k) bad("mean/scale need one value per index");
  if (projection.rows() != k || projection.cols() < 1 || projection.cols() > k)
    bad("projection has the wrong shape (" + std::to_string(projection.rows()) + " x " +
        std::to_string(projection.cols()) + " for " + std::to_string(k) +
        " dimensions: at most as many out as in)");
  if (centroids.rows() != c || centroids.cols() != projection.cols())
    bad("centroids have the wrong shape");
  if (spreads.size() != c || counts.size() != std::size_t(c))
    bad("one spread and count per category");
  if (!mean.allFinite() || !scale.allFinite() || !projection.allFinite() ||
      !centroids.allFinite() || !spreads.allFinite())
    bad("non-finite value");
  if ((scale.array() <= 0).any()) bad("scale must be > 0");
  if ((spreads.array() < 0).any()) bad("spread must be >= 0");
  if (!(within_var > 0) || !std::isfinite(within_var)) bad("within_var must be > 0");
  if (!(held_out_radius >= 0) || !std::isfinite(held_out_radius))
    bad("held_out_radius must be >= 0");
}

double EmbeddingClassifier::pooled_spread() const noexcept {
  return std::sqrt(within_var * double(dims()));
}

int EmbeddingClassifier::classify(std::span<const double> e, Scratch& s,
                                  std::span<double> distances) const noexcept {
  const auto k = Eigen::Index(indices.size());
  const auto none = [&] {
    std::fill(distances.begin(), distances.end(), std::numeric_limits<double>::infinity());
    return -1;
  };
  if (s.z.size() != k || s.y.size() != projection.cols()) return none();  // not make_scratch()'s
  for (Eigen::Index i = 0; i < k; ++i) {
    const double x = e[std::size_t(indices[std::size_t(i)])];
    if (!std::isfinite(x)) return none();
    s.z[i] = (x - mean[i]) / scale[i];
  }
  s.y.noalias() = projection.transpose() * s.z;
  int best = -1;
  for (Eigen::Index c = 0; c < centroids.rows(); ++c) {
    const double d = (centroids.row(c).transpose() - s.y).norm();
    distances[std::size_t(c)] = d;
    if (best < 0 || d < distances[std::size_t(best)]) best = int(c);
  }
  return best;
}

void EmbeddingClassifier::posterior(std::span<const double> d, std::span<double> p) const noexcept {
  double dmin = std::numeric_limits<double>::infinity();
  for (double x : d) dmin = std::min(dmin, x);
  if (!std::isfinite(dmin)) {
    std::fill(p.begin(), p.end(), 1.0 / double(p.size()));
    return;
  }
  double sum = 0;
  for (std::size_t c = 0; c < d.size(); ++c) {
    // relative to the nearest, so the largest term is exp(0) = 1 and nothing underflows to 0/0
    p[c] = std::exp(-(d[c] * d[c] - dmin * dmin) / (2 * within_var));
    sum += p[c];
  }
  for (double& x : p) x /= sum;
}

namespace {

/// Category centroids (the mean of the clips' means) and the projection learnt from the rows
/// `rows` of the standardised z.
struct Fit {
  Eigen::MatrixXd projection, centroids;  // centroids in the projected space
  Eigen::VectorXd clips;                  // per category
};

Fit fit(const Eigen::MatrixXd& z, std::span<const int> labels, std::span<const int> groups,
        std::span<const Eigen::Index> rows, Eigen::Index c, const ClassifierSpec& spec) {
  const Eigen::Index k = z.cols();
  Fit f;
  GroupMeans means = mean_of_group_means(z, labels, groups, rows, c);
  const Eigen::MatrixXd& cen = means.centroids;
  f.clips = std::move(means.groups);
  if (spec.lda) {
    // S_w = sum_r (z_r - c_l)(z_r - c_l)^T = Z^T Z - sum_l (S_l c_l^T + c_l S_l^T - n_l c_l c_l^T),
    // S_l the sum of category l's rows: no n x k residual matrix.
    Eigen::MatrixXd sw = Eigen::MatrixXd::Zero(k, k);
    if (Eigen::Index(rows.size()) == z.rows()) {
      sw.selfadjointView<Eigen::Lower>().rankUpdate(z.transpose());
    } else {
      Eigen::MatrixXd zr(Eigen::Index(rows.size()), k);
      for (std::size_t i = 0; i < rows.size(); ++i) zr.row(Eigen::Index(i)) = z.row(rows[i]);
      sw.selfadjointView<Eigen::Lower>().rankUpdate(zr.transpose());
    }
    sw = sw.selfadjointView<Eigen::Lower>();
    Eigen::MatrixXd class_sum = Eigen::MatrixXd::Zero(c, k);
    Eigen::VectorXd class_n = Eigen::VectorXd::Zero(c);
    for (const Eigen::Index r : rows) {
      class_sum.row(labels[std::size_t(r)]) += z.row(r);
      class_n[labels[std::size_t(r)]] += 1;
    }
    Eigen::Index present = 0;
    for (Eigen::Index i = 0; i < c; ++i) {
      if (f.clips[i] == 0) continue;
      ++present;
      const Eigen::VectorXd s = class_sum.row(i).transpose(), ci = cen.row(i).transpose();
      sw -= s * ci.transpose() + ci * s.transpose() - class_n[i] * ci * ci.transpose();
    }
    sw /= double(rows.size());
    const double mu = sw.trace() / double(k);
    sw = (1 - spec.shrinkage) * sw + spec.shrinkage * mu * Eigen::MatrixXd::Identity(k, k);
    // S_b: the present categories' centroids about their mean, each weighted alike
    Eigen::MatrixXd cp(present, k);
    for (Eigen::Index i = 0, row = 0; i < c; ++i)
      if (f.clips[i] > 0) cp.row(row++) = cen.row(i);
    const Eigen::MatrixXd cc = cp.rowwise() - cp.colwise().mean();
    const Eigen::MatrixXd sb = (cc.transpose() * cc) / double(present);
    Eigen::GeneralizedSelfAdjointEigenSolver<Eigen::MatrixXd> es(sb, sw);
    if (es.info() != Eigen::Success) bad("LDA eigen decomposition failed (singular scatter?)");
    const Eigen::Index p = std::min<Eigen::Index>(c - 1, k);
    // eigenvalues ascending: the leading ones are the last columns
    f.projection = es.eigenvectors().rightCols(p).rowwise().reverse();
  } else {
    f.projection = Eigen::MatrixXd::Identity(k, k);
  }
  f.centroids = cen * f.projection;
  return f;
}

/// Folds of whole clips for calibrating the held-out radius: each category's clips in turn.
constexpr int kCalibrationFolds = 5;

}  // namespace

namespace {

void check_training(const Eigen::MatrixXd& z, std::span<const int> labels,
                    std::span<const int> groups, std::span<const int> takes, Eigen::Index c,
                    const ClassifierSpec& spec) {
  const Eigen::Index n = z.rows();
  if (std::size_t(n) != labels.size() || std::size_t(n) != groups.size())
    bad("one label and group per row");
  if (takes.size() != groups.size()) bad("one take per row");
  if (c < 2) bad("at least 2 categories are needed");
  if (spec.indices.empty()) bad("no embedding dimensions");
  if (!(spec.shrinkage >= 0 && spec.shrinkage <= 1)) bad("shrinkage must be in [0, 1]");
  if (!(spec.false_unknown >= 0 && spec.false_unknown < 1)) bad("false_unknown must be in [0, 1)");
  if (!spec.weights.empty() && spec.weights.size() != spec.indices.size())
    bad("one weight per index");
  for (double w : spec.weights)
    if (!(w > 0 && std::isfinite(w))) bad("weights must be finite and > 0");
  if (z.cols() != Eigen::Index(spec.indices.size())) bad("x needs one column per index");
  if (!z.allFinite()) bad("non-finite training value");
  for (int l : labels)
    if (l < 0 || l >= c) bad("label " + std::to_string(l) + " out of range");
}

/// The distance within which 1 - false_unknown of the windows held out of their category
/// fall from the centroid of its other clips (folds of whole takes: each category's takes
/// dealt to the folds in turn; a model learnt without a fold measures how far a take it has
/// not seen falls), and how many windows were measured; (0, 0) where none can be.
std::pair<double, std::size_t> calibrate_held_out(const Eigen::MatrixXd& z,
                                               std::span<const int> labels,
                                               std::span<const int> groups,
                                               std::span<const int> takes, Eigen::Index c,
                                               const ClassifierSpec& spec) {
  const Eigen::Index n = z.rows();
  std::map<int, int> fold_of, dealt;  // take -> fold; category -> takes dealt
  for (Eigen::Index r = 0; r < n; ++r)
    if (const int t = takes[std::size_t(r)]; !fold_of.count(t))
      fold_of[t] = dealt[labels[std::size_t(r)]]++ % kCalibrationFolds;
  std::vector<double> held_out;
  for (int fold = 0; fold < kCalibrationFolds; ++fold) {
    std::vector<Eigen::Index> in, out;
    for (Eigen::Index r = 0; r < n; ++r)
      (fold_of[takes[std::size_t(r)]] == fold ? out : in).push_back(r);
    if (out.empty()) continue;
    // With one clip a category, a fold can hold every clip (nothing left to fit) or all but
    // one category's (LDA has no direction between categories then): no measure there.
    std::set<int> left;
    for (const Eigen::Index r : in) left.insert(labels[std::size_t(r)]);
    if (left.empty() || (spec.lda && left.size() < 2)) continue;
    const Fit without = fit(z, labels, groups, in, c, spec);
    for (const Eigen::Index r : out) {
      const int l = labels[std::size_t(r)];
      if (without.clips[l] == 0) continue;  // the category's only clip
      // (each fold's projection is scaled as the final one, w^T S w = 1: distances compare)
      held_out.push_back((z.row(r) * without.projection - without.centroids.row(l)).norm());
    }
  }
  if (held_out.empty()) return {0.0, 0};
  const auto q = std::size_t(std::ceil((1 - spec.false_unknown) * double(held_out.size()))) - 1;
  std::nth_element(held_out.begin(), held_out.begin() + std::ptrdiff_t(q), held_out.end());
  return {held_out[q], held_out.size()};
}

}  // namespace

EmbeddingClassifier EmbeddingClassifier::train(Eigen::MatrixXd z, std::span<const int> labels,
                                               std::span<const int> groups,
                                               const std::vector<std::string>& names,
                                               const ClassifierSpec& spec,
                                               std::span<const int> takes) {
  const Eigen::Index n = z.rows();
  const auto c = Eigen::Index(names.size());
  if (takes.empty()) takes = groups;
  check_training(z, labels, groups, takes, c, spec);
  const auto k = Eigen::Index(spec.indices.size());
  EmbeddingClassifier m;
  m.names = names;
  m.indices = spec.indices;
  m.mean = z.colwise().mean().transpose();
  z.rowwise() -= m.mean.transpose();
  m.scale = (z.array().square().colwise().sum() / double(n)).sqrt().transpose();
  for (Eigen::Index j = 0; j < k; ++j)
    if (!(m.scale[j] > 1e-12)) m.scale[j] = 1.0;  // a constant dimension carries nothing
  for (std::size_t j = 0; j < spec.weights.size(); ++j) m.scale[Eigen::Index(j)] /= spec.weights[j];
  z.array().rowwise() /= m.scale.transpose().array();

  std::vector<Eigen::Index> all(static_cast<std::size_t>(n));
  for (Eigen::Index r = 0; r < n; ++r) all[std::size_t(r)] = r;
  const Fit f = fit(z, labels, groups, all, c, spec);
  for (Eigen::Index i = 0; i < c; ++i)
    if (f.clips[i] == 0) bad("category '" + names[std::size_t(i)] + "' has no training window");
  m.projection = f.projection;
  const Eigen::MatrixXd y = z * m.projection;
  m.centroids = f.centroids;
  m.spreads = Eigen::VectorXd::Zero(c);
  m.counts.assign(std::size_t(c), 0);
  double ss = 0;
  for (Eigen::Index r = 0; r < n; ++r) {
    const int l = labels[std::size_t(r)];
    const double d2 = (y.row(r) - m.centroids.row(l)).squaredNorm();
    m.spreads[l] += d2;
    ss += d2;
    ++m.counts[std::size_t(l)];
  }
  for (Eigen::Index i = 0; i < c; ++i)
    m.spreads[i] = std::sqrt(m.spreads[i] / double(m.counts[std::size_t(i)]));
  m.within_var = std::max(ss / double(n) / double(y.cols()), 1e-12);
  if (spec.false_unknown > 0)
    std::tie(m.held_out_radius, m.held_out_windows) =
        calibrate_held_out(z, labels, groups, takes, c, spec);
  int max_index = 0;
  for (int i : spec.indices) max_index = std::max(max_index, i);
  m.validate(std::size_t(max_index) + 1);
  return m;
}

GroupMeans mean_of_group_means(const Eigen::MatrixXd& z, std::span<const int> labels,
                               std::span<const int> groups, std::span<const Eigen::Index> rows,
                               Eigen::Index categories) {
  const Eigen::Index k = z.cols();
  std::map<int, std::pair<Eigen::VectorXd, std::size_t>> sums;  // group -> sum of rows, rows
  std::map<int, int> label_of;
  for (const Eigen::Index r : rows) {
    const int g = groups[std::size_t(r)];
    auto [it, fresh] = sums.try_emplace(g, Eigen::VectorXd::Zero(k), 0);
    it->second.first += z.row(r).transpose();
    ++it->second.second;
    label_of[g] = labels[std::size_t(r)];
  }
  GroupMeans m{Eigen::MatrixXd::Zero(categories, k), Eigen::VectorXd::Zero(categories)};
  for (const auto& [g, sum] : sums) {
    m.centroids.row(label_of[g]) += (sum.first / double(sum.second)).transpose();
    m.groups[label_of[g]] += 1;
  }
  for (Eigen::Index i = 0; i < categories; ++i)
    if (m.groups[i] > 0) m.centroids.row(i) /= m.groups[i];
  return m;
}

}  // namespace kinespec::dsp
