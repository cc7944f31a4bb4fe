// kinespec study: the offline study of METHOD.md section 6 and beyond it. See kStudyUsage.
//
// The stages, in order: parse_options -> read_clips -> compute_spectra -> evaluate_grid (the
// Grid: every filter x cut-off x (k1, k2)) -> summarise (per family: best without weights, best
// on the grid, bootstrap intervals) -> search_real_valued -> write_tables -> draw_figures ->
// write_report -> print_summary.
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <thread>

#include "clip_set.hpp"
#include "commands.hpp"
#include "dsp/bootstrap.hpp"
#include "dsp/clip_features.hpp"
#include "dsp/cluster.hpp"
#include "dsp/optimize.hpp"
#include "dsp/resample.hpp"
#include "mocap/feature_input.hpp"
#include "offline_options.hpp"
#include "resources.hpp"

namespace kinespec::tools {

const std::string kStudyUsage = R"(usage: kinespec study DIR -o OUTDIR [options]

Reproduces the study behind the features (METHOD.md section 6) on labelled clips
DIR/<category>/<clip>.<bvh|amc> (frame rates from DIR/MANIFEST.tsv where listed): for every
filter family, cut-off and integer weight pair (k1, k2) in 0..K x 0..K, the Davies-Bouldin
index of the clips' (q1, qc) points grouped by category, and next to it the leave-one-out
nearest-centroid accuracy. Each clip's spectrum is computed once per filter setting; the
weights only re-weight it. Then, per family, a Nelder-Mead search over real-valued (k1, k2) in
[0, M]^2 (M = --search-max), started from the best grid point at its cut-off. The report gives
95% bootstrap intervals over the clips (1000 resamples within each category).

Writes to OUTDIR: summary.csv (the table), grid.csv (every DB and accuracy), points.csv
(q1(k), qc(k) for every clip, filter, cut-off: everything else is computed from it),
clips.csv (used and skipped clips, with reasons), optimized.csv, report.md and figures/
(SVG and PNG, drawn by tools/study_plots.py with Debian's matplotlib).

  -o, --output OUTDIR   where to write (created)
  --filters LIST        comma-separated of gaussian, ideal, butterworth, chebyshev1 (default all)
  --application A       for butterworth/chebyshev1: causal | zero-phase (default) |
                        frequency-domain; gaussian and ideal are always frequency-domain
  --cutoffs A:B:S       cut-offs in Hz from A to B in steps of S (default 1:9:1)
  --k-max K             integer weights 0..K (default 10)
  --search-max M        the real-valued search may go up to M (default 2 K), beyond the grid
  --order N             IIR order (default 4)
  --ripple-db D         Chebyshev I ripple (default 0.5)
  --resample-hz R       bring every clip to R Hz before the features
  --pelvis root|hips    pelvis frame orientation (default root)
)" + std::string(kProfileFileHelp) +
                                R"(  --threads N           worker threads (default: all cores)
  --no-plots            skip the figures
  --python PATH         interpreter for the figures (default /usr/bin/python3)
)";

namespace {
namespace fs = std::filesystem;

constexpr int kBootstrapResamples = 1000;
constexpr double kIntervalLevel = 0.95;

struct StudyOptions {
  std::string dir, outdir;
  std::vector<dsp::FilterFamily> families;
  dsp::FilterApplication iir_application = dsp::FilterApplication::zero_phase;
  std::vector<double> cutoffs;
  int kmax = 10;
  double search_max = 20;
  int order = 4;
  double ripple_db = 0.5;
  std::optional<double> resample_hz;
  mocap::PelvisOrientation pelvis = mocap::PelvisOrientation::root_joint;
  std::string profile_file;  ///< --profile ("": profile.txt beside the clips, or detection)
  int threads = 1;
  bool plots = true;
  std::string python;

  /// The filter of one (family, cut-off) setting: IIR families as --application says, the
  /// others in the frequency domain.
  [[nodiscard]] dsp::OfflineFilterSpec filter(dsp::FilterFamily family, double cutoff) const {
    dsp::OfflineFilterSpec o;
    o.family = family;
    o.application =
        dsp::is_iir(family) ? iir_application : dsp::FilterApplication::frequency_domain;
    o.order = order;
    o.cutoff_hz = cutoff;
    o.ripple_db = ripple_db;
    return o;
  }
};

struct ClipData {
  LabelledClip meta;
  std::string skeleton, format;
  double rate_hz = 0, file_rate_hz = 0;
  std::size_t frames = 0;
  std::vector<double> channels;
  std::string skipped;  // reason, if not used
};

/// The clips found and the ones used, with their categories.
struct ClipTable {
  std::vector<ClipData> all;
  std::vector<std::size_t> used;        // indices into all
  std::vector<std::string> categories;  // in order of first use
  std::vector<int> labels;              // per used clip, index into categories
  [[nodiscard]] const ClipData& used_clip(std::size_t u) const { return all[used[u]]; }
};

struct Setting {
  dsp::FilterFamily family;
  double cutoff;
};

struct ClipFeatures {          // one clip at one setting
  std::vector<double> q1, qc;  // per integer k
  std::size_t frames_used = 0;
  std::string error;
};

struct GridPoint {
  double db = NAN, loo = NAN;
};

/// Every (family, cut-off) setting x integer weights (k1, k2): the clips' features and, per
/// point, DB and leave-one-out accuracy.
class Grid {
 public:
  Grid(const StudyOptions& o, std::size_t clips) : nk_(std::size_t(o.kmax + 1)) {
    for (auto f : o.families)
      for (double c : o.cutoffs) settings_.push_back({f, c});
    features_.assign(settings_.size(), std::vector<ClipFeatures>(clips));
    points_.resize(settings_.size() * nk_ * nk_);
  }
  [[nodiscard]] std::size_t settings() const noexcept { return settings_.size(); }
  [[nodiscard]] std::size_t weights() const noexcept { return nk_; }  // k = 0..weights()-1
  [[nodiscard]] const Setting& setting(std::size_t si) const { return settings_[si]; }
  [[nodiscard]] ClipFeatures& features(std::size_t si, std::size_t u) { return features_[si][u]; }
  [[nodiscard]] const ClipFeatures& features(std::size_t si, std::size_t u) const {
    return features_[si][u];
  }
  [[nodiscard]] GridPoint& at(std::size_t si, std::size_t k1, std::size_t k2) {
    return points_[(si * nk_ + k1) * nk_ + k2];
  }
  [[nodiscard]] const GridPoint& at(std::size_t si, std::size_t k1, std::size_t k2) const {
    return points_[(si * nk_ + k1) * nk_ + k2];
  }
  /// The clips' (q1, qc) at a grid point, one row per used clip (NaN where a clip failed).
  [[nodiscard]] Eigen::MatrixXd clip_points(std::size_t si, std::size_t k1, std::size_t k2) const {
    const auto& fs = features_[si];
    Eigen::MatrixXd p(Eigen::Index(fs.size()), 2);
    for (std::size_t u = 0; u < fs.size(); ++u) {
      p(Eigen::Index(u), 0) = fs[u].q1.empty() ? NAN : fs[u].q1[k1];
      p(Eigen::Index(u), 1) = fs[u].qc.empty() ? NAN : fs[u].qc[k2];
    }
    return p;
  }
  /// Calls f(si, k1, k2) for every grid point of `family`, in order.
  template <class F>
  void for_each_point(dsp::FilterFamily family, F&& f) const {
    for (std::size_t si = 0; si < settings_.size(); ++si) {
      if (settings_[si].family != family) continue;
      for (std::size_t k1 = 0; k1 < nk_; ++k1)
        for (std::size_t k2 = 0; k2 < nk_; ++k2) f(si, k1, k2);
    }
  }

 private:
  std::size_t nk_;
  std::vector<Setting> settings_;
  std::vector<std::vector<ClipFeatures>> features_;  // [setting][used clip]
  std::vector<GridPoint> points_;
};

/// Per family: the best cut-off without weights, the best grid point, the real-valued search
/// from it, and bootstrap intervals over the clips.
struct Summary {
  dsp::FilterFamily family;
  std::string application;
  std::size_t unw_si = 0;  // best cut-off without weights
  GridPoint unw;
  std::size_t best_si = 0, best_k1 = 0, best_k2 = 0;
  GridPoint best;
  double opt_k1 = NAN, opt_k2 = NAN;
  GridPoint opt;
  int evaluations = 0;
  dsp::Interval unw_db_ci, unw_loo_ci, best_db_ci, best_loo_ci;
  dsp::Interval weight_gain_ci;  // DB without weights - DB at the best grid point, paired
};

std::string fmt(double v, int prec = 6) {
  if (!std::isfinite(v)) return "nan";
  std::ostringstream os;
  os.precision(prec);
  os << v;
  return os.str();
}

std::string full(double v) {
  if (!std::isfinite(v)) return "nan";
  char b[40];
  std::snprintf(b, sizeof b, "%.17g", v);
  return b;
}

std::string interval(const dsp::Interval& i, int prec = 3, double scale = 1) {
  return "[" + fmt(scale * i.lo, prec) + ", " + fmt(scale * i.hi, prec) + "]";
}

/// Runs f(0..n-1) on `threads` threads. Progress goes to stderr: a live `\r` line on a
/// terminal, otherwise one line when done (no carriage returns in a log file).
template <class F>
void parallel_for(std::size_t n, int threads, F&& f, const char* what) {
  std::atomic<std::size_t> next{0}, done{0};
  std::vector<std::thread> pool;
  for (int t = 0; t < threads; ++t) {
    pool.emplace_back([&] {
      for (std::size_t i = next++; i < n; i = next++) {
        f(i);
        ++done;
      }
    });
  }
  const bool tty = ::isatty(STDERR_FILENO);
  const auto start = std::chrono::steady_clock::now();
  auto elapsed = [&] {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  };
  while (done < n) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    if (tty) std::fprintf(stderr, "\rstudy: %s %zu/%zu (%.1f s)", what, done.load(), n, elapsed());
  }
  for (auto& th : pool) th.join();
  std::fprintf(stderr, "%sstudy: %s %zu/%zu done in %.1f s\n", tty ? "\r" : "", what, n, n,
               elapsed());
}

std::vector<double> parse_cutoffs(const std::string& s) {
  std::vector<double> out;
  double a = 0, b = 0, st = 0;
  char c1 = 0, c2 = 0;
  std::istringstream is(s);
  if (!(is >> a >> c1 >> b >> c2 >> st) || c1 != ':' || c2 != ':' || st <= 0 || b < a)
    throw cli::UsageError("--cutoffs: '" + s + "' (expected A:B:STEP, e.g. 1:9:1)");
  for (double x = a; x <= b + 1e-9; x += st) out.push_back(std::round(x * 1e9) / 1e9);
  return out;
}

StudyOptions parse_options(cli::Args& args) {
  StudyOptions o;
  args.alias("-o", "output");
  o.outdir = args.required("output");
  std::stringstream list(args.value_or("filters", "gaussian,ideal,butterworth,chebyshev1"));
  for (std::string f; std::getline(list, f, ',');)
    o.families.push_back(dsp::parse_filter_family(f));
  if (o.families.empty()) throw cli::UsageError("--filters is empty");
  o.iir_application = dsp::parse_filter_application(args.value_or("application", "zero-phase"));
  o.cutoffs = parse_cutoffs(args.value_or("cutoffs", "1:9:1"));
  o.kmax = int(args.integer_or("k-max", 10));
  if (o.kmax < 0 || o.kmax > 20) throw cli::UsageError("--k-max must be 0..20");
  o.search_max = args.number_or("search-max", 2.0 * o.kmax);
  if (!(o.search_max >= o.kmax) || o.search_max > 40)
    throw cli::UsageError("--search-max must be in [k-max, 40]");
  o.order = int(args.integer_or("order", 4));
  o.ripple_db = args.number_or("ripple-db", 0.5);
  o.resample_hz = args.number("resample-hz");
  if (o.resample_hz && *o.resample_hz <= 0) throw cli::UsageError("--resample-hz must be > 0");
  o.pelvis = parse_pelvis(args);
  o.profile_file = parse_profile_file(args);
  o.threads = int(args.integer_or("threads", std::max(1u, std::thread::hardware_concurrency())));
  o.plots = !args.flag("no-plots");
  o.python = args.value_or("python", "/usr/bin/python3");
  const auto pos = args.positionals();
  if (pos.size() != 1) throw cli::UsageError("expected one DIR");
  o.dir = pos[0];
  return o;
}

/// Reads one clip: forward kinematics and feature channels at its (manifest's) rate, resampled
/// if asked; `skipped` says why it cannot be used.
void read_clip(ClipData& c, const StudyOptions& o) {
  try {
    auto lc = mocap::load_clip(c.meta.path, std::nullopt, o.profile_file);
    c.file_rate_hz = lc.clip.rate_hz();
    if (c.meta.rate_hz) {  // the manifest's rate
      if (!(*c.meta.rate_hz > 0 && std::isfinite(*c.meta.rate_hz)))
        throw std::runtime_error(c.meta.path + ": MANIFEST.tsv rate " + fmt(*c.meta.rate_hz) +
                                 " Hz must be > 0");
      lc.clip.frame_time_s = 1.0 / *c.meta.rate_hz;
    }
    auto in = mocap::feature_input(lc, o.pelvis);
    c.skeleton = lc.profile.name;
    c.format = lc.clip.format;
    c.rate_hz = in.rate_hz;
    c.frames = in.frames;
    c.channels = std::move(in.channels);
    if (o.resample_hz) {
      c.channels =
          dsp::resample_columns(c.channels, dsp::kFeatureChannels, c.rate_hz, *o.resample_hz);
      c.frames = c.channels.size() / dsp::kFeatureChannels;
      c.rate_hz = *o.resample_hz;
    }
    if (c.frames < 16) c.skipped = "only " + std::to_string(c.frames) + " frames (need 16)";
    for (double cut : o.cutoffs)
      if (cut >= c.rate_hz / 2 && c.skipped.empty())
        c.skipped = "cut-off " + fmt(cut) + " Hz is at or above its Nyquist frequency (" +
                    fmt(c.rate_hz / 2) + " Hz)";
  } catch (const std::exception& e) {
    c.skipped = e.what();
  }
}

ClipTable read_clips(const StudyOptions& o) {
  ClipTable t;
  const auto listed = list_clips(o.dir);
  t.all.resize(listed.size());
  parallel_for(
      listed.size(), o.threads,
      [&](std::size_t i) {
        t.all[i].meta = listed[i];
        read_clip(t.all[i], o);
      },
      "reading clips");
  std::map<std::string, int> id;
  for (std::size_t i = 0; i < t.all.size(); ++i) {
    if (!t.all[i].skipped.empty()) continue;
    t.used.push_back(i);
    const auto [it, added] = id.emplace(t.all[i].meta.category, int(t.categories.size()));
    if (added) t.categories.push_back(t.all[i].meta.category);
    t.labels.push_back(it->second);
  }
  if (t.categories.size() < 2)
    throw std::runtime_error(o.dir + ": fewer than 2 categories with usable clips");
  return t;
}

/// One spectrum per (clip, setting): IIR settings one task each; a clip's frequency-domain
/// settings in one task (each channel's FFT once for every cut-off). Stores q1(k), qc(k).
void compute_spectra(Grid& grid, const ClipTable& clips, const StudyOptions& o) {
  auto store = [&](std::size_t si, std::size_t u, const dsp::ClipSpectrum& cs) {
    ClipFeatures& cf = grid.features(si, u);
    cf.frames_used = cs.used.size() + 1;  // speed samples -> frames
    for (std::size_t k = 0; k < grid.weights(); ++k) {
      cf.q1.push_back(dsp::weighted_log_integral(cs.psd, cs.df_hz, double(k)));
      cf.qc.push_back(dsp::weighted_log_integral(cs.curvature, cs.df_hz, double(k)));
    }
  };
  auto filter_of = [&](std::size_t si) {
    return o.filter(grid.setting(si).family, grid.setting(si).cutoff);
  };
  struct Task {
    std::size_t u;
    std::vector<std::size_t> settings;
    bool frequency_domain;
  };
  std::vector<Task> tasks;
  for (std::size_t u = 0; u < clips.used.size(); ++u) {
    Task fd{u, {}, true};
    for (std::size_t si = 0; si < grid.settings(); ++si) {
      if (filter_of(si).application == dsp::FilterApplication::frequency_domain)
        fd.settings.push_back(si);
      else
        tasks.push_back({u, {si}, false});
    }
    if (!fd.settings.empty()) tasks.push_back(fd);
  }
  // long clips first, for a balanced pool
  std::stable_sort(tasks.begin(), tasks.end(), [&](const Task& a, const Task& b) {
    return clips.used_clip(a.u).frames * a.settings.size() >
           clips.used_clip(b.u).frames * b.settings.size();
  });
  parallel_for(
      tasks.size(), o.threads,
      [&](std::size_t ti) {
        const Task& t = tasks[ti];
        const ClipData& c = clips.used_clip(t.u);
        try {
          if (t.frequency_domain) {
            std::vector<dsp::OfflineFilterSpec> specs;
            for (std::size_t si : t.settings) specs.push_back(filter_of(si));
            const auto blocks = dsp::filter_frequency_domain_many(c.channels, dsp::kFeatureChannels,
                                                                  c.rate_hz, specs);
            for (std::size_t k = 0; k < t.settings.size(); ++k)
              store(t.settings[k], t.u,
                    dsp::spectrum_of_filtered(blocks[k], dsp::kFeatureChannels, c.rate_hz));
          } else {
            store(t.settings[0], t.u,
                  dsp::clip_spectrum(c.channels, dsp::kFeatureChannels, c.rate_hz,
                                     filter_of(t.settings[0])));
          }
        } catch (const std::exception& e) {
          for (std::size_t si : t.settings) grid.features(si, t.u).error = e.what();
        }
      },
      "spectra");
}

GridPoint evaluate(const Eigen::MatrixXd& p, const std::vector<int>& labels) {
  GridPoint g;
  if (!p.allFinite()) return g;
  g.db = dsp::davies_bouldin(p, labels);
  g.loo = dsp::leave_one_out_accuracy(p, labels);
  return g;
}

void evaluate_grid(Grid& grid, const ClipTable& clips, int threads) {
  parallel_for(
      grid.settings(), threads,
      [&](std::size_t si) {
        for (std::size_t k1 = 0; k1 < grid.weights(); ++k1)
          for (std::size_t k2 = 0; k2 < grid.weights(); ++k2)
            grid.at(si, k1, k2) = evaluate(grid.clip_points(si, k1, k2), clips.labels);
      },
      "grid");
}

Eigen::MatrixXd rows_of(const Eigen::MatrixXd& p, std::span<const std::size_t> rows) {
  Eigen::MatrixXd r(Eigen::Index(rows.size()), p.cols());
  for (std::size_t i = 0; i < rows.size(); ++i)
    r.row(Eigen::Index(i)) = p.row(Eigen::Index(rows[i]));
  return r;
}

/// DB's interval over resampled clips; and the accuracy's, from the clips' leave-one-out
/// outcomes on the whole set (a resample's duplicates would leave a copy of the held-out clip in).
dsp::Interval db_interval(const Eigen::MatrixXd& p, const std::vector<int>& labels) {
  if (!p.allFinite()) return {};
  std::vector<int> sub(labels.size());
  return dsp::stratified_bootstrap(
      labels,
      [&](std::span<const std::size_t> rows) {
        for (std::size_t i = 0; i < rows.size(); ++i) sub[i] = labels[rows[i]];
        return dsp::davies_bouldin(rows_of(p, rows), sub);
      },
      kBootstrapResamples, kIntervalLevel);
}

dsp::Interval accuracy_interval(const Eigen::MatrixXd& p, const std::vector<int>& labels) {
  if (!p.allFinite()) return {};
  const auto right = dsp::leave_one_out_outcomes(p, labels);
  return dsp::stratified_bootstrap(
      labels,
      [&](std::span<const std::size_t> rows) {
        double n = 0;
        for (std::size_t r : rows) n += right[r];
        return n / double(rows.size());
      },
      kBootstrapResamples, kIntervalLevel);
}

/// DB(a) - DB(b) on the same resampled clips.
dsp::Interval db_difference_interval(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b,
                                     const std::vector<int>& labels) {
  if (!a.allFinite() || !b.allFinite()) return {};
  std::vector<int> sub(labels.size());
  return dsp::stratified_bootstrap(
      labels,
      [&](std::span<const std::size_t> rows) {
        for (std::size_t i = 0; i < rows.size(); ++i) sub[i] = labels[rows[i]];
        return dsp::davies_bouldin(rows_of(a, rows), sub) -
               dsp::davies_bouldin(rows_of(b, rows), sub);
      },
      kBootstrapResamples, kIntervalLevel);
}

std::vector<Summary> summarise(const Grid& grid, const ClipTable& clips, const StudyOptions& o) {
  std::vector<Summary> summary;
  for (auto fam : o.families) {
    Summary s;
    s.family = fam;
    s.application = dsp::to_string(o.filter(fam, 1).application);
    grid.for_each_point(fam, [&](std::size_t si, std::size_t k1, std::size_t k2) {
      const GridPoint& g = grid.at(si, k1, k2);
      if (!std::isfinite(g.db)) return;
      if (k1 == 0 && k2 == 0 && !(g.db >= s.unw.db)) {  // (NaN at first)
        s.unw = g;
        s.unw_si = si;
      }
      if (!(g.db >= s.best.db)) {
        s.best = g;
        s.best_si = si;
        s.best_k1 = k1;
        s.best_k2 = k2;
      }
    });
    summary.push_back(s);
  }
  parallel_for(
      summary.size(), o.threads,
      [&](std::size_t i) {
        Summary& s = summary[i];
        const auto unw = grid.clip_points(s.unw_si, 0, 0);
        const auto best = grid.clip_points(s.best_si, s.best_k1, s.best_k2);
        s.unw_db_ci = db_interval(unw, clips.labels);
        s.unw_loo_ci = accuracy_interval(unw, clips.labels);
        s.best_db_ci = db_interval(best, clips.labels);
        s.best_loo_ci = accuracy_interval(best, clips.labels);
        s.weight_gain_ci = db_difference_interval(unw, best, clips.labels);
      },
      "bootstrap intervals");
  return summary;
}

/// Nelder-Mead over real-valued (k1, k2) in [0, search_max]^2 from the best grid point, at its
/// cut-off (each clip's spectrum recomputed once, then only re-weighted).
void search_real_valued(std::vector<Summary>& summary, const Grid& grid, const ClipTable& clips,
                        const StudyOptions& o) {
  parallel_for(
      summary.size(), o.threads,
      [&](std::size_t i) {
        Summary& s = summary[i];
        if (!std::isfinite(s.best.db)) return;
        std::vector<dsp::ClipSpectrum> spectra(clips.used.size());
        const auto spec = o.filter(grid.setting(s.best_si).family, grid.setting(s.best_si).cutoff);
        for (std::size_t u = 0; u < clips.used.size(); ++u) {
          const ClipData& c = clips.used_clip(u);
          spectra[u] = dsp::clip_spectrum(c.channels, dsp::kFeatureChannels, c.rate_hz, spec);
        }
        auto points_at = [&](double k1, double k2) {
          Eigen::MatrixXd p(Eigen::Index(spectra.size()), 2);
          for (std::size_t u = 0; u < spectra.size(); ++u) {
            const auto f = spectra[u].features({k1, k2});
            p(Eigen::Index(u), 0) = f.q1;
            p(Eigen::Index(u), 1) = f.qc;
          }
          return p;
        };
        auto f = [&](const Eigen::VectorXd& k) {
          const auto p = points_at(k[0], k[1]);
          return p.allFinite() ? dsp::davies_bouldin(p, clips.labels) : NAN;
        };
        Eigen::VectorXd x0(2), lo = Eigen::VectorXd::Zero(2),
                               hi = Eigen::VectorXd::Constant(2, o.search_max);
        x0 << double(s.best_k1), double(s.best_k2);
        const auto r = dsp::minimize_nelder_mead(f, x0, lo, hi, 0.5, 1e-4, 1e-9, 400);
        s.opt_k1 = r.x[0];
        s.opt_k2 = r.x[1];
        s.opt = evaluate(points_at(r.x[0], r.x[1]), clips.labels);
        s.evaluations = r.evaluations;
      },
      "real-valued search");
}

std::ofstream open_output(const StudyOptions& o, const std::string& name) {
  std::ofstream f(fs::path(o.outdir) / name);
  if (!f) throw std::runtime_error(o.outdir + "/" + name + ": cannot write");
  return f;
}

/// clips.csv, points.csv, grid.csv, summary.csv, optimized.csv.
void write_tables(const StudyOptions& o, const ClipTable& clips, const Grid& grid,
                  const std::vector<Summary>& summary) {
  fs::create_directories(fs::path(o.outdir) / "figures");
  const std::size_t nk = grid.weights();
  auto setting_columns = [&](std::size_t si) {
    const Setting& st = grid.setting(si);
    return std::string(dsp::to_string(st.family)) + "," +
           dsp::to_string(o.filter(st.family, st.cutoff).application) + "," + fmt(st.cutoff);
  };
  {
    auto f = open_output(o, "clips.csv");
    f << "clip,category,status,reason,format,skeleton,file_rate_hz,rate_hz,frames\n";
    for (const auto& c : clips.all) {
      std::string reason = c.skipped;
      std::replace(reason.begin(), reason.end(), ',', ';');
      std::replace(reason.begin(), reason.end(), '\n', ' ');
      f << c.meta.name << "," << c.meta.category << "," << (c.skipped.empty() ? "used" : "skipped")
        << "," << reason << "," << c.format << "," << c.skeleton << "," << fmt(c.file_rate_hz)
        << "," << fmt(c.rate_hz) << "," << c.frames << "\n";
    }
  }
  {
    auto f = open_output(o, "points.csv");
    f << "filter,application,cutoff_hz,clip,category,frames_used";
    for (std::size_t k = 0; k < nk; ++k) f << ",q1_k" << k;
    for (std::size_t k = 0; k < nk; ++k) f << ",qc_k" << k;
    f << "\n";
    for (std::size_t si = 0; si < grid.settings(); ++si)
      for (std::size_t u = 0; u < clips.used.size(); ++u) {
        const auto& cf = grid.features(si, u);
        f << setting_columns(si) << "," << clips.used_clip(u).meta.name << ","
          << clips.used_clip(u).meta.category << "," << cf.frames_used;
        for (std::size_t k = 0; k < nk; ++k) f << "," << (cf.q1.empty() ? "nan" : full(cf.q1[k]));
        for (std::size_t k = 0; k < nk; ++k) f << "," << (cf.qc.empty() ? "nan" : full(cf.qc[k]));
        f << "\n";
      }
  }
  {
    auto f = open_output(o, "grid.csv");
    f << "filter,application,cutoff_hz,k1,k2,db,loo_accuracy\n";
    for (std::size_t si = 0; si < grid.settings(); ++si)
      for (std::size_t k1 = 0; k1 < nk; ++k1)
        for (std::size_t k2 = 0; k2 < nk; ++k2) {
          const auto& g = grid.at(si, k1, k2);
          f << setting_columns(si) << "," << k1 << "," << k2 << "," << full(g.db) << ","
            << full(g.loo) << "\n";
        }
  }
  {
    auto f = open_output(o, "summary.csv");
    f << "filter,application,db_unweighted,cutoff_unweighted_hz,loo_unweighted,db_min,k1,k2,"
         "cutoff_hz,loo_at_min,db_unweighted_lo,db_unweighted_hi,loo_unweighted_lo,"
         "loo_unweighted_hi,db_min_lo,db_min_hi,loo_at_min_lo,loo_at_min_hi,weight_gain_lo,"
         "weight_gain_hi\n";
    for (const auto& s : summary) {
      f << dsp::to_string(s.family) << "," << s.application << "," << full(s.unw.db) << ","
        << fmt(grid.setting(s.unw_si).cutoff) << "," << full(s.unw.loo) << "," << full(s.best.db)
        << "," << s.best_k1 << "," << s.best_k2 << "," << fmt(grid.setting(s.best_si).cutoff) << ","
        << full(s.best.loo);
      for (const auto& i :
           {s.unw_db_ci, s.unw_loo_ci, s.best_db_ci, s.best_loo_ci, s.weight_gain_ci})
        f << "," << full(i.lo) << "," << full(i.hi);
      f << "\n";
    }
  }
  {
    auto f = open_output(o, "optimized.csv");
    f << "filter,application,cutoff_hz,start_k1,start_k2,start_db,k1,k2,db,loo_accuracy,gain,"
         "evaluations\n";
    for (const auto& s : summary)
      f << dsp::to_string(s.family) << "," << s.application << ","
        << fmt(grid.setting(s.best_si).cutoff) << "," << s.best_k1 << "," << s.best_k2 << ","
        << full(s.best.db) << "," << full(s.opt_k1) << "," << full(s.opt_k2) << ","
        << full(s.opt.db) << "," << full(s.opt.loo) << "," << full(s.best.db - s.opt.db) << ","
        << s.evaluations << "\n";
  }
}

/// The figures (tools/study_plots.py from the CSVs). Returns what went wrong, or "".
std::string draw_figures(const StudyOptions& o) {
  const std::string cmd =
      "'" + o.python + "' '" + study_plot_script() + "' '" + o.outdir + "' 2>&1";
  std::FILE* pipe = ::popen(cmd.c_str(), "r");
  if (!pipe) return "cannot run " + cmd;
  std::string output;
  char b[512];
  while (std::fgets(b, sizeof b, pipe)) output += b;
  if (::pclose(pipe) != 0) return "figure script failed (" + cmd + "): " + output;
  return "";
}

/// The conclusion, from the numbers: the family with the lowest DB, what its weights bought
/// (paired interval over the clips), and what these figures cannot say.
void write_conclusion(std::ostream& r, const Grid& grid, const ClipTable& clips,
                      const std::vector<Summary>& summary) {
  const Summary* top = nullptr;
  for (const auto& s : summary)
    if (std::isfinite(s.best.db) && (!top || s.best.db < top->best.db)) top = &s;
  r << "## Conclusion\n\n";
  if (!top) {
    r << "No setting gave finite features for every clip; nothing to conclude.\n\n";
    return;
  }
  r << "The categories group best with **" << dsp::to_string(top->family) << "** ("
    << top->application << ") at " << fmt(grid.setting(top->best_si).cutoff)
    << " Hz with weights k1 = " << top->best_k1 << ", k2 = " << top->best_k2 << ": DB "
    << fmt(top->best.db, 4) << " " << interval(top->best_db_ci) << ", leave-one-out accuracy "
    << fmt(100 * top->best.loo, 3) << "% " << interval(top->best_loo_ci, 3, 100) << ". Without "
    << "weights the same family reaches DB " << fmt(top->unw.db, 4) << " "
    << interval(top->unw_db_ci) << " at " << fmt(grid.setting(top->unw_si).cutoff) << " Hz; ";
  const auto& g = top->weight_gain_ci;
  if (g.lo > 0)
    r << "the weights lower DB by " << fmt(top->unw.db - top->best.db, 3) << " " << interval(g)
      << " on the same resampled clips, an improvement these clips resolve.";
  else
    r << "the weights lower DB by " << fmt(top->unw.db - top->best.db, 3) << " " << interval(g)
      << " on the same resampled clips: an interval that reaches 0, so these clips do not "
         "resolve it.";
  r << " The real-valued search moves it to DB " << fmt(top->opt.db, 4) << " at (k1, k2) = ("
    << fmt(top->opt_k1, 3) << ", " << fmt(top->opt_k2, 3) << ").\n\n"
    << "Read with care: every minimum here is chosen on the same " << clips.used.size()
    << " clips it is measured on (the best of " << grid.settings() * grid.weights() * grid.weights()
    << " grid points is optimistic), the intervals do not include that choice, and clips of one "
       "category by one performer measure new takes of known people, not new people.\n\n";
}

void write_report(const StudyOptions& o, const ClipTable& clips, const Grid& grid,
                  const std::vector<Summary>& summary, double took_s,
                  const std::string& plot_error) {
  auto r = open_output(o, "report.md");
  std::time_t now = std::time(nullptr);
  char date[64];
  std::strftime(date, sizeof date, "%Y-%m-%d %H:%M UTC", std::gmtime(&now));
  const auto cut = [&](std::size_t si) { return fmt(grid.setting(si).cutoff) + " Hz"; };
  r << "# kinespec study of `" << o.dir << "`\n\n"
    << "Made " << date << " by `kinespec study` in " << fmt(took_s, 3) << " s (" << o.threads
    << " threads). " << clips.used.size() << " clips used in " << clips.categories.size()
    << " categories, " << clips.all.size() - clips.used.size() << " skipped. Filters "
    << o.families.size() << " x cut-offs " << o.cutoffs.size() << " (" << fmt(o.cutoffs.front())
    << ".." << fmt(o.cutoffs.back()) << " Hz) x weights (k1, k2) in 0.." << o.kmax
    << " (the real-valued search in [0, " << fmt(o.search_max) << "]^2); IIR order " << o.order
    << ", Chebyshev ripple " << fmt(o.ripple_db) << " dB, IIR applied "
    << dsp::to_string(o.iir_application) << "; pelvis frame from the "
    << (o.pelvis == mocap::PelvisOrientation::root_joint ? "root joint's orientation"
                                                         : "hips and spine")
    << "; "
    << (o.resample_hz ? "every clip resampled to " + fmt(*o.resample_hz) + " Hz"
                      : std::string("each clip at its own rate"))
    << ".\n\n"
    << "**DB** is the Davies-Bouldin index of the clips' (q1, qc) points grouped by category: "
       "lower is better grouping. **Accuracy** is the leave-one-out nearest-centroid accuracy: "
       "how often the nearest category centroid, computed without the clip, is the clip's own "
       "category. Brackets are 95% bootstrap intervals over the clips ("
    << kBootstrapResamples
    << " resamples, each category's clips drawn with replacement, its count kept; DB "
       "recomputed per resample, accuracy from the clips' leave-one-out outcomes). Every number "
       "comes from `summary.csv`, `optimized.csv` and `grid.csv`, which `points.csv` "
       "regenerates.\n\n";
  write_conclusion(r, grid, clips, summary);
  r << "## Without weights (k1 = k2 = 0), at the best cut-off\n\n"
    << "| filter | applied | cut-off | DB | accuracy |\n|---|---|---|---|---|\n";
  for (const auto& s : summary)
    r << "| " << dsp::to_string(s.family) << " | " << s.application << " | " << cut(s.unw_si)
      << " | " << fmt(s.unw.db, 4) << " " << interval(s.unw_db_ci) << " | "
      << fmt(100 * s.unw.loo, 3) << "% " << interval(s.unw_loo_ci, 3, 100) << " |\n";
  r << "\n## The best integer weights on the grid\n\n"
    << "The (cut-off, k1, k2) of least DB. *Weights' gain*: DB without weights minus DB here, "
       "with its interval on the same resampled clips (above 0: the weights help).\n\n"
    << "| filter | cut-off | k1 | k2 | DB | accuracy | weights' gain |\n"
    << "|---|---|---|---|---|---|---|\n";
  for (const auto& s : summary)
    r << "| " << dsp::to_string(s.family) << " | " << cut(s.best_si) << " | " << s.best_k1 << " | "
      << s.best_k2 << " | " << fmt(s.best.db, 4) << " " << interval(s.best_db_ci) << " | "
      << fmt(100 * s.best.loo, 3) << "% " << interval(s.best_loo_ci, 3, 100) << " | "
      << fmt(s.unw.db - s.best.db, 3) << " " << interval(s.weight_gain_ci) << " |\n";
  r << "\n## Real-valued weights (Nelder-Mead from the best grid point, same cut-off)\n\n"
    << "*Search gain*: DB at the best grid point minus DB at the searched weights (never "
       "negative: the search starts there).\n\n"
    << "| filter | cut-off | k1 | k2 | DB | search gain | accuracy | evaluations |\n"
    << "|---|---|---|---|---|---|---|---|\n";
  for (const auto& s : summary)
    r << "| " << dsp::to_string(s.family) << " | " << cut(s.best_si) << " | " << fmt(s.opt_k1, 4)
      << " | " << fmt(s.opt_k2, 4) << " | " << fmt(s.opt.db, 4) << " | "
      << fmt(s.best.db - s.opt.db, 3) << " | " << fmt(100 * s.opt.loo, 3) << "% | " << s.evaluations
      << " |\n";
  r << "\n## Figures\n\n";
  if (!o.plots)
    r << "Not drawn (--no-plots).\n\n";
  else if (!plot_error.empty())
    r << "Not drawn: " << plot_error << "\n\n";
  else {
    for (const auto& s : summary) {
      const std::string f = dsp::to_string(s.family);
      r << "### " << f << "\n\n"
        << "![" << f << ": clips in the (q1, qc) plane, without weights at " << cut(s.unw_si)
        << " and with the best weights at " << cut(s.best_si)
        << " (each panel its own axes)](figures/scatter_" << f << ".svg)\n\n"
        << "![" << f << ": DB over (k1, k2) at " << cut(s.best_si)
        << ", log colour scale](figures/heatmap_" << f << ".svg)\n\n";
    }
    r << "![DB against cut-off, per filter](figures/db_vs_cutoff.svg)\n\n"
      << "PNG copies of every figure are beside the SVGs.\n\n";
  }
  r << "## Clips used\n\n| clip | category | format | skeleton | file rate | rate used | frames "
       "|\n|---|---|---|---|---|---|---|\n";
  for (std::size_t i : clips.used) {
    const auto& c = clips.all[i];
    r << "| " << c.meta.name << " | " << c.meta.category << " | " << c.format << " | " << c.skeleton
      << " | " << fmt(c.file_rate_hz) << " Hz | " << fmt(c.rate_hz) << " Hz"
      << (c.meta.rate_hz && std::abs(*c.meta.rate_hz - c.file_rate_hz) > 1e-6 ? " (manifest)" : "")
      << " | " << c.frames << " |\n";
  }
  r << "\n## Clips skipped\n\n";
  if (clips.used.size() == clips.all.size()) {
    r << "None.\n";
    return;
  }
  r << "| clip | reason |\n|---|---|\n";
  for (const auto& c : clips.all)
    if (!c.skipped.empty()) r << "| " << c.meta.name << " | " << c.skipped << " |\n";
}

void print_summary(const StudyOptions& o, const ClipTable& clips, const Grid& grid,
                   const std::vector<Summary>& summary, double took_s) {
  std::printf("%-12s %-16s %9s %7s %8s %9s %3s %3s %7s %8s %8s %8s %9s\n", "filter", "applied",
              "DB(k=0)", "cut", "LOO", "DBmin", "k1", "k2", "cut", "LOO", "k1*", "k2*", "DB*");
  for (const auto& s : summary)
    std::printf(
        "%-12s %-16s %9.4f %6.0fHz %7.1f%% %9.4f %3zu %3zu %5.0fHz %7.1f%% %8.3f %8.3f %9.4f\n",
        dsp::to_string(s.family), s.application.c_str(), s.unw.db, grid.setting(s.unw_si).cutoff,
        100 * s.unw.loo, s.best.db, s.best_k1, s.best_k2, grid.setting(s.best_si).cutoff,
        100 * s.best.loo, s.opt_k1, s.opt_k2, s.opt.db);
  std::printf("study: %zu clips used, %zu skipped; %.2f s; report %s/report.md\n",
              clips.used.size(), clips.all.size() - clips.used.size(), took_s, o.outdir.c_str());
}

}  // namespace

int cmd_study(cli::Args& args) {
  const StudyOptions o = parse_options(args);
  const auto start = std::chrono::steady_clock::now();
  const ClipTable clips = read_clips(o);
  Grid grid(o, clips.used.size());
  compute_spectra(grid, clips, o);
  evaluate_grid(grid, clips, o.threads);
  auto summary = summarise(grid, clips, o);
  search_real_valued(summary, grid, clips, o);
  write_tables(o, clips, grid, summary);
  const double took_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  const std::string plot_error = o.plots ? draw_figures(o) : "";
  if (!plot_error.empty()) std::fprintf(stderr, "study: %s\n", plot_error.c_str());
  write_report(o, clips, grid, summary, took_s, plot_error);
  print_summary(o, clips, grid, summary, took_s);
  return plot_error.empty() ? 0 : 1;
}

}  // namespace kinespec::tools
