#include "study.hpp"

#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <map>
#include <sstream>
#include <thread>

#include "dsp/clip_features.hpp"
#include "dsp/cluster.hpp"
#include "dsp/optimize.hpp"
#include "dsp/resample.hpp"

namespace kinespec::learn {

std::string study_number(double v, int precision) {
  if (!std::isfinite(v)) return "nan";
  std::ostringstream os;
  os.precision(precision);
  os << v;
  return os.str();
}

namespace {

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

/// Reads one clip: forward kinematics and feature channels at its (manifest's) rate, resampled
/// if asked; `skipped` says why it cannot be used.
void read_clip(ClipData& c, const StudySettings& o) {
  try {
    auto lc = mocap::load_clip(c.meta.path, std::nullopt, o.profile_file);
    c.file_rate_hz = lc.clip.rate_hz();
    if (c.meta.rate_hz) {  // the manifest's rate
      if (!(*c.meta.rate_hz > 0 && std::isfinite(*c.meta.rate_hz)))
        throw std::runtime_error(c.meta.path + ": MANIFEST.tsv rate " + study_number(*c.meta.rate_hz) +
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
        c.skipped = "cut-off " + study_number(cut) + " Hz is at or above its Nyquist frequency (" +
                    study_number(c.rate_hz / 2) + " Hz)";
  } catch (const std::exception& e) {
    c.skipped = e.what();
  }
}

ClipTable read_clips(const StudySettings& o) {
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
void compute_spectra(Grid& grid, const ClipTable& clips, const StudySettings& o) {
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

std::vector<Summary> summarise(const Grid& grid, const ClipTable& clips, const StudySettings& o) {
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
                        const StudySettings& o) {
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

}  // namespace

Study run_study(const StudySettings& o) {
  ClipTable clips = read_clips(o);
  Grid grid(o, clips.used.size());
  compute_spectra(grid, clips, o);
  evaluate_grid(grid, clips, o.threads);
  auto summary = summarise(grid, clips, o);
  search_real_valued(summary, grid, clips, o);
  return {std::move(clips), std::move(grid), std::move(summary)};
}

}  // namespace kinespec::learn
