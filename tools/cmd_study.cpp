// kinespec study: the offline study of METHOD.md section 6 and beyond it. See kHelp.
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <mutex>
#include <sstream>
#include <thread>

#include "clip_set.hpp"
#include "commands.hpp"
#include "dsp/clip_features.hpp"
#include "dsp/cluster.hpp"
#include "dsp/optimize.hpp"
#include "dsp/resample.hpp"
#include "mocap/feature_input.hpp"
#include "pipeline_options.hpp"
#include "resources.hpp"

namespace kinespec::tools {

namespace {
namespace fs = std::filesystem;

const std::string kHelp = R"(usage: kinespec study DIR -o OUTDIR [options]

Reproduces the study behind the features (METHOD.md section 6) on labelled clips
DIR/<category>/<clip>.<bvh|amc> (frame rates from DIR/MANIFEST.tsv where listed): for every
filter family, cut-off and integer weight pair (k1, k2) in 0..K x 0..K, the Davies-Bouldin
index of the clips' (q1, qc) points grouped by category, and next to it the leave-one-out
nearest-centroid accuracy. Each clip's spectrum is computed once per filter setting; the
weights only re-weight it. Then, per family, a Nelder-Mead search over real-valued (k1, k2) in
[0, M]^2 (M = --search-max), started from the best grid point at its cut-off.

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
  --threads N           worker threads (default: all cores)
  --no-plots            skip the figures
  --python PATH         interpreter for the figures (default /usr/bin/python3)
)";

struct ClipData {
  LabelledClip meta;
  std::string skeleton, format;
  double rate_hz = 0, file_rate_hz = 0;
  std::size_t frames = 0;
  std::vector<double> channels;
  std::string skipped;  // reason, if not used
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
  const auto start = std::chrono::steady_clock::now();
  while (done < n) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    const double el =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    std::fprintf(stderr, "\rstudy: %s %zu/%zu (%.1f s)", what, done.load(), n, el);
  }
  for (auto& th : pool) th.join();
  std::fprintf(stderr, "\rstudy: %s %zu/%zu done in %.1f s\n", what, n, n,
               std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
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

}  // namespace

int cmd_study(cli::Args& args) {
  if (args.help()) {
    std::cout << kHelp;
    return 0;
  }
  args.alias("-o", "output");
  const std::string outdir = args.required("output");
  std::vector<dsp::FilterFamily> families;
  {
    std::string list = args.value_or("filters", "gaussian,ideal,butterworth,chebyshev1");
    std::stringstream ss(list);
    std::string f;
    while (std::getline(ss, f, ',')) families.push_back(dsp::parse_filter_family(f));
    if (families.empty()) throw cli::UsageError("--filters is empty");
  }
  const auto iir_app = dsp::parse_filter_application(args.value_or("application", "zero-phase"));
  const auto cutoffs = parse_cutoffs(args.value_or("cutoffs", "1:9:1"));
  const int kmax = int(args.integer_or("k-max", 10));
  if (kmax < 0 || kmax > 20) throw cli::UsageError("--k-max must be 0..20");
  const double search_max = args.number_or("search-max", 2.0 * kmax);
  if (!(search_max >= kmax) || search_max > 40)
    throw cli::UsageError("--search-max must be in [k-max, 40]");
  const int order = int(args.integer_or("order", 4));
  const double ripple = args.number_or("ripple-db", 0.5);
  const auto resample = args.number("resample-hz");
  if (resample && *resample <= 0) throw cli::UsageError("--resample-hz must be > 0");
  const std::string pelvis_s = args.value_or("pelvis", "root");
  if (pelvis_s != "root" && pelvis_s != "hips") throw cli::UsageError("--pelvis: root or hips");
  const auto pelvis = pelvis_s == "root" ? mocap::PelvisOrientation::root_joint
                                         : mocap::PelvisOrientation::hips_and_spine;
  const int threads =
      int(args.integer_or("threads", std::max(1u, std::thread::hardware_concurrency())));
  const bool plots = !args.flag("no-plots");
  const std::string python = args.value_or("python", "/usr/bin/python3");
  const auto pos = args.positionals();
  if (pos.size() != 1) throw cli::UsageError("expected one DIR");
  const std::string dir = pos[0];
  const auto t_start = std::chrono::steady_clock::now();

  // 1. Clips: read, forward kinematics, feature channels.
  const auto listed = list_clips(dir);
  std::vector<ClipData> clips(listed.size());
  parallel_for(
      listed.size(), threads,
      [&](std::size_t i) {
        ClipData& c = clips[i];
        c.meta = listed[i];
        try {
          auto lc = mocap::load_clip(c.meta.path);
          c.file_rate_hz = lc.clip.rate_hz();
          if (c.meta.rate_hz) {  // the manifest's rate
            if (!(*c.meta.rate_hz > 0 && std::isfinite(*c.meta.rate_hz)))
              throw std::runtime_error(c.meta.path + ": MANIFEST.tsv rate " + fmt(*c.meta.rate_hz) +
                                       " Hz must be > 0");
            lc.clip.frame_time_s = 1.0 / *c.meta.rate_hz;
          }
          auto in = mocap::feature_input(lc.clip, lc.profile, pelvis);
          c.skeleton = lc.profile.name;
          c.format = lc.clip.format;
          c.rate_hz = in.rate_hz;
          c.frames = in.frames;
          c.channels = std::move(in.channels);
          if (resample) {
            c.channels =
                dsp::resample_columns(c.channels, dsp::kFeatureChannels, c.rate_hz, *resample);
            c.frames = c.channels.size() / dsp::kFeatureChannels;
            c.rate_hz = *resample;
          }
          if (c.frames < 16) c.skipped = "only " + std::to_string(c.frames) + " frames (need 16)";
          for (double cut : cutoffs)
            if (cut >= c.rate_hz / 2 && c.skipped.empty())
              c.skipped = "cut-off " + fmt(cut) + " Hz is at or above its Nyquist frequency (" +
                          fmt(c.rate_hz / 2) + " Hz)";
        } catch (const std::exception& e) {
          c.skipped = e.what();
        }
      },
      "reading clips");
  std::vector<std::size_t> used;
  for (std::size_t i = 0; i < clips.size(); ++i)
    if (clips[i].skipped.empty()) used.push_back(i);
  std::map<std::string, int> cat_id;
  std::vector<std::string> cats;
  for (std::size_t i : used)
    if (cat_id.emplace(clips[i].meta.category, int(cats.size())).second)
      cats.push_back(clips[i].meta.category);
  if (cats.size() < 2)
    throw std::runtime_error(dir + ": fewer than 2 categories with usable clips");

  // 2. Spectra: one per (clip, family, cut-off). IIR families per (clip, family, cut-off);
  // frequency-domain families per clip (each channel's FFT once for every cut-off).
  std::vector<Setting> settings;
  for (auto f : families)
    for (double c : cutoffs) settings.push_back({f, c});
  const std::size_t ns = settings.size(), nk = std::size_t(kmax + 1);
  std::vector<std::vector<ClipFeatures>> feat(ns, std::vector<ClipFeatures>(used.size()));
  auto spec_of = [&](const Setting& s) {
    dsp::OfflineFilterSpec o;
    o.family = s.family;
    const bool iir =
        s.family == dsp::FilterFamily::butterworth || s.family == dsp::FilterFamily::chebyshev1;
    o.application = iir ? iir_app : dsp::FilterApplication::frequency_domain;
    o.order = order;
    o.cutoff_hz = s.cutoff;
    o.ripple_db = ripple;
    return o;
  };
  auto store = [&](std::size_t si, std::size_t ui, const dsp::ClipSpectrum& cs) {
    ClipFeatures& cf = feat[si][ui];
    cf.frames_used = cs.used.size() + 1;  // speed samples -> frames
    for (std::size_t k = 0; k < nk; ++k) {
      cf.q1.push_back(dsp::weighted_log_integral(cs.psd, cs.df_hz, double(k)));
      cf.qc.push_back(dsp::weighted_log_integral(cs.curvature, cs.df_hz, double(k)));
    }
  };
  struct Task {
    std::size_t ui;
    std::vector<std::size_t> settings;
    bool freq;
  };
  std::vector<Task> tasks;
  for (std::size_t ui = 0; ui < used.size(); ++ui) {
    Task fd{ui, {}, true};
    for (std::size_t si = 0; si < ns; ++si) {
      if (spec_of(settings[si]).application == dsp::FilterApplication::frequency_domain)
        fd.settings.push_back(si);
      else
        tasks.push_back({ui, {si}, false});
    }
    if (!fd.settings.empty()) tasks.push_back(fd);
  }
  // long clips first, for a balanced pool
  std::stable_sort(tasks.begin(), tasks.end(), [&](const Task& a, const Task& b) {
    return clips[used[a.ui]].frames * a.settings.size() >
           clips[used[b.ui]].frames * b.settings.size();
  });
  parallel_for(
      tasks.size(), threads,
      [&](std::size_t ti) {
        const Task& t = tasks[ti];
        const ClipData& c = clips[used[t.ui]];
        try {
          if (t.freq) {
            std::vector<dsp::OfflineFilterSpec> specs;
            for (std::size_t si : t.settings) specs.push_back(spec_of(settings[si]));
            const auto blocks = dsp::filter_frequency_domain_many(c.channels, dsp::kFeatureChannels,
                                                                  c.rate_hz, specs);
            for (std::size_t k = 0; k < t.settings.size(); ++k)
              store(t.settings[k], t.ui,
                    dsp::spectrum_of_filtered(blocks[k], dsp::kFeatureChannels, c.rate_hz));
          } else {
            const std::size_t si = t.settings[0];
            store(si, t.ui,
                  dsp::clip_spectrum(c.channels, dsp::kFeatureChannels, c.rate_hz,
                                     spec_of(settings[si])));
          }
        } catch (const std::exception& e) {
          for (std::size_t si : t.settings) feat[si][t.ui].error = e.what();
        }
      },
      "spectra");

  // 3. The grid.
  std::vector<int> labels;
  for (std::size_t i : used) labels.push_back(cat_id.at(clips[i].meta.category));
  auto points_at = [&](std::size_t si, double k1, double k2,
                       const std::vector<dsp::ClipSpectrum>* spectra) {
    Eigen::MatrixXd p(Eigen::Index(used.size()), 2);
    for (std::size_t u = 0; u < used.size(); ++u) {
      if (spectra) {
        const auto f = (*spectra)[u].features({k1, k2});
        p(Eigen::Index(u), 0) = f.q1;
        p(Eigen::Index(u), 1) = f.qc;
      } else {
        p(Eigen::Index(u), 0) = feat[si][u].q1.empty() ? NAN : feat[si][u].q1[std::size_t(k1)];
        p(Eigen::Index(u), 1) = feat[si][u].qc.empty() ? NAN : feat[si][u].qc[std::size_t(k2)];
      }
    }
    return p;
  };
  auto evaluate = [&](const Eigen::MatrixXd& p) {
    GridPoint g;
    if (!p.allFinite()) return g;
    g.db = dsp::davies_bouldin(p, labels);
    g.loo = dsp::leave_one_out_accuracy(p, labels);
    return g;
  };
  std::vector<GridPoint> grid(ns * nk * nk);
  parallel_for(
      ns, threads,
      [&](std::size_t si) {
        for (std::size_t k1 = 0; k1 < nk; ++k1)
          for (std::size_t k2 = 0; k2 < nk; ++k2)
            grid[(si * nk + k1) * nk + k2] =
                evaluate(points_at(si, double(k1), double(k2), nullptr));
      },
      "grid");

  // 4. Summary per family, and the real-valued search from the best grid point.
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
  };
  std::vector<Summary> summary;
  for (auto fam : families) {
    Summary s{fam, dsp::to_string(spec_of({fam, 1}).application), 0, {}, 0, 0, 0, {}, NAN, NAN, {},
              0};
    bool first_u = true, first_b = true;
    for (std::size_t si = 0; si < ns; ++si) {
      if (settings[si].family != fam) continue;
      const GridPoint& u = grid[(si * nk + 0) * nk + 0];
      if (std::isfinite(u.db) && (first_u || u.db < s.unw.db)) {
        s.unw = u;
        s.unw_si = si;
        first_u = false;
      }
      for (std::size_t k1 = 0; k1 < nk; ++k1)
        for (std::size_t k2 = 0; k2 < nk; ++k2) {
          const GridPoint& g = grid[(si * nk + k1) * nk + k2];
          if (std::isfinite(g.db) && (first_b || g.db < s.best.db)) {
            s.best = g;
            s.best_si = si;
            s.best_k1 = k1;
            s.best_k2 = k2;
            first_b = false;
          }
        }
    }
    summary.push_back(s);
  }
  parallel_for(
      summary.size(), threads,
      [&](std::size_t i) {
        Summary& s = summary[i];
        if (!std::isfinite(s.best.db)) return;
        std::vector<dsp::ClipSpectrum> spectra(used.size());
        const auto spec = spec_of(settings[s.best_si]);
        for (std::size_t u = 0; u < used.size(); ++u) {
          const ClipData& c = clips[used[u]];
          spectra[u] = dsp::clip_spectrum(c.channels, dsp::kFeatureChannels, c.rate_hz, spec);
        }
        auto f = [&](const Eigen::VectorXd& k) {
          const auto p = points_at(s.best_si, k[0], k[1], &spectra);
          return p.allFinite() ? dsp::davies_bouldin(p, labels) : NAN;
        };
        Eigen::VectorXd x0(2), lo = Eigen::VectorXd::Zero(2),
                               hi = Eigen::VectorXd::Constant(2, search_max);
        x0 << double(s.best_k1), double(s.best_k2);
        const auto r = dsp::minimize_nelder_mead(f, x0, lo, hi, 0.5, 1e-4, 1e-9, 400);
        s.opt_k1 = r.x[0];
        s.opt_k2 = r.x[1];
        s.opt = evaluate(points_at(s.best_si, r.x[0], r.x[1], &spectra));
        s.evaluations = r.evaluations;
      },
      "real-valued search");

  // 5. Files.
  fs::create_directories(fs::path(outdir) / "figures");
  auto open = [&](const std::string& name) {
    std::ofstream o(fs::path(outdir) / name);
    if (!o) throw std::runtime_error(outdir + "/" + name + ": cannot write");
    return o;
  };
  {
    auto o = open("clips.csv");
    o << "clip,category,status,reason,format,skeleton,file_rate_hz,rate_hz,frames\n";
    for (const auto& c : clips) {
      std::string reason = c.skipped;
      std::replace(reason.begin(), reason.end(), ',', ';');
      std::replace(reason.begin(), reason.end(), '\n', ' ');
      o << c.meta.name << "," << c.meta.category << "," << (c.skipped.empty() ? "used" : "skipped")
        << "," << reason << "," << c.format << "," << c.skeleton << "," << fmt(c.file_rate_hz)
        << "," << fmt(c.rate_hz) << "," << c.frames << "\n";
    }
  }
  {
    auto o = open("points.csv");
    o << "filter,application,cutoff_hz,clip,category,frames_used";
    for (std::size_t k = 0; k < nk; ++k) o << ",q1_k" << k;
    for (std::size_t k = 0; k < nk; ++k) o << ",qc_k" << k;
    o << "\n";
    for (std::size_t si = 0; si < ns; ++si)
      for (std::size_t u = 0; u < used.size(); ++u) {
        const auto& f = feat[si][u];
        o << dsp::to_string(settings[si].family) << ","
          << dsp::to_string(spec_of(settings[si]).application) << "," << fmt(settings[si].cutoff)
          << "," << clips[used[u]].meta.name << "," << clips[used[u]].meta.category << ","
          << f.frames_used;
        for (std::size_t k = 0; k < nk; ++k) o << "," << (f.q1.empty() ? "nan" : full(f.q1[k]));
        for (std::size_t k = 0; k < nk; ++k) o << "," << (f.qc.empty() ? "nan" : full(f.qc[k]));
        o << "\n";
      }
  }
  {
    auto o = open("grid.csv");
    o << "filter,application,cutoff_hz,k1,k2,db,loo_accuracy\n";
    for (std::size_t si = 0; si < ns; ++si)
      for (std::size_t k1 = 0; k1 < nk; ++k1)
        for (std::size_t k2 = 0; k2 < nk; ++k2) {
          const auto& g = grid[(si * nk + k1) * nk + k2];
          o << dsp::to_string(settings[si].family) << ","
            << dsp::to_string(spec_of(settings[si]).application) << "," << fmt(settings[si].cutoff)
            << "," << k1 << "," << k2 << "," << full(g.db) << "," << full(g.loo) << "\n";
        }
  }
  {
    auto o = open("summary.csv");
    o << "filter,application,db_unweighted,cutoff_unweighted_hz,loo_unweighted,db_min,k1,k2,cutoff_"
         "hz,loo_at_min\n";
    for (const auto& s : summary)
      o << dsp::to_string(s.family) << "," << s.application << "," << full(s.unw.db) << ","
        << fmt(settings[s.unw_si].cutoff) << "," << full(s.unw.loo) << "," << full(s.best.db) << ","
        << s.best_k1 << "," << s.best_k2 << "," << fmt(settings[s.best_si].cutoff) << ","
        << full(s.best.loo) << "\n";
    auto p = open("optimized.csv");
    p << "filter,application,cutoff_hz,start_k1,start_k2,start_db,k1,k2,db,loo_accuracy,gain,"
         "evaluations\n";
    for (const auto& s : summary)
      p << dsp::to_string(s.family) << "," << s.application << ","
        << fmt(settings[s.best_si].cutoff) << "," << s.best_k1 << "," << s.best_k2 << ","
        << full(s.best.db) << "," << full(s.opt_k1) << "," << full(s.opt_k2) << ","
        << full(s.opt.db) << "," << full(s.opt.loo) << "," << full(s.best.db - s.opt.db) << ","
        << s.evaluations << "\n";
  }
  const double took =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();

  // 6. Figures (matplotlib, from the CSVs) and the report.
  std::string plot_error;
  if (plots) {
    const std::string script = study_plot_script();
    const std::string cmd = "'" + python + "' '" + script + "' '" + outdir + "' 2>&1";
    std::FILE* pipe = ::popen(cmd.c_str(), "r");
    std::string outp;
    if (pipe) {
      char b[512];
      while (std::fgets(b, sizeof b, pipe)) outp += b;
      const int rc = ::pclose(pipe);
      if (rc != 0) plot_error = "figure script failed (" + cmd + "): " + outp;
    } else {
      plot_error = "cannot run " + cmd;
    }
    if (!plot_error.empty()) std::fprintf(stderr, "study: %s\n", plot_error.c_str());
  }
  {
    auto r = open("report.md");
    std::time_t now = std::time(nullptr);
    char date[64];
    std::strftime(date, sizeof date, "%Y-%m-%d %H:%M UTC", std::gmtime(&now));
    r << "# kinespec study of `" << dir << "`\n\n"
      << "Made " << date << " by `kinespec study` in " << fmt(took, 3) << " s (" << threads
      << " threads). " << used.size() << " clips used in " << cats.size() << " categories, "
      << clips.size() - used.size() << " skipped. "
      << "Filters " << families.size() << " x cut-offs " << cutoffs.size() << " ("
      << fmt(cutoffs.front()) << ".." << fmt(cutoffs.back()) << " Hz) x weights (k1, k2) in 0.."
      << kmax << " (the real-valued search in [0, " << fmt(search_max) << "]^2); IIR order "
      << order << ", Chebyshev ripple " << fmt(ripple) << " dB, IIR applied "
      << dsp::to_string(iir_app) << "; pelvis frame from the "
      << (pelvis_s == "root" ? "root joint's orientation" : "hips and spine") << "; "
      << (resample ? "every clip resampled to " + fmt(*resample) + " Hz"
                   : std::string("each clip at its own rate"))
      << ".\n\n"
      << "Lower Davies-Bouldin (DB) is better grouping; LOO is the leave-one-out nearest-centroid "
         "accuracy (how often the "
         "nearest category centroid, computed without the clip, is the clip's own category). Every "
         "number here comes from "
         "`summary.csv`, `optimized.csv` and `grid.csv`, which `points.csv` regenerates.\n\n"
      << "## Summary\n\n"
      << "| filter | applied | DB, no weights | at cut-off | LOO | min DB | k1 | k2 | at cut-off | "
         "LOO | real-valued k1 | k2 | DB | gain | LOO |\n"
      << "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n";
    for (const auto& s : summary) {
      r << "| " << dsp::to_string(s.family) << " | " << s.application << " | " << fmt(s.unw.db, 4)
        << " | " << fmt(settings[s.unw_si].cutoff) << " Hz | " << fmt(100 * s.unw.loo, 3) << "% | "
        << fmt(s.best.db, 4) << " | " << s.best_k1 << " | " << s.best_k2 << " | "
        << fmt(settings[s.best_si].cutoff) << " Hz | " << fmt(100 * s.best.loo, 3) << "% | "
        << fmt(s.opt_k1, 4) << " | " << fmt(s.opt_k2, 4) << " | " << fmt(s.opt.db, 4) << " | "
        << fmt(s.best.db - s.opt.db, 3) << " | " << fmt(100 * s.opt.loo, 3) << "% |\n";
    }
    r << "\n## Figures\n\n";
    if (!plots)
      r << "Not drawn (--no-plots).\n\n";
    else if (!plot_error.empty())
      r << "Not drawn: " << plot_error << "\n\n";
    else
      for (const auto& s : summary) {
        const std::string f = dsp::to_string(s.family);
        r << "### " << f << "\n\n"
          << "![" << f
          << ": clips in the (q1, qc) plane, without weights and with the best "
             "weights](figures/scatter_"
          << f << ".svg)\n\n"
          << "![" << f << ": DB over (k1, k2) at the best cut-off](figures/heatmap_" << f
          << ".svg)\n\n";
      }
    if (plots && plot_error.empty())
      r << "![DB against cut-off, per filter](figures/db_vs_cutoff.svg)\n\n";
    r << "PNG copies of every figure are beside the SVGs.\n\n## Clips used\n\n| clip | category | "
         "format | skeleton | file rate | rate used | frames |\n|---|---|---|---|---|---|---|\n";
    for (std::size_t i : used) {
      const auto& c = clips[i];
      r << "| " << c.meta.name << " | " << c.meta.category << " | " << c.format << " | "
        << c.skeleton << " | " << fmt(c.file_rate_hz) << " Hz | " << fmt(c.rate_hz) << " Hz"
        << (c.meta.rate_hz && std::abs(*c.meta.rate_hz - c.file_rate_hz) > 1e-6 ? " (manifest)"
                                                                                : "")
        << " | " << c.frames << " |\n";
    }
    r << "\n## Clips skipped\n\n";
    if (used.size() == clips.size())
      r << "None.\n";
    else {
      r << "| clip | reason |\n|---|---|\n";
      for (const auto& c : clips)
        if (!c.skipped.empty()) r << "| " << c.meta.name << " | " << c.skipped << " |\n";
    }
  }
  std::printf("%-12s %-16s %9s %7s %8s %9s %3s %3s %7s %8s %8s %8s %9s\n", "filter", "applied",
              "DB(k=0)", "cut", "LOO", "DBmin", "k1", "k2", "cut", "LOO", "k1*", "k2*", "DB*");
  for (const auto& s : summary)
    std::printf(
        "%-12s %-16s %9.4f %6.0fHz %7.1f%% %9.4f %3zu %3zu %5.0fHz %7.1f%% %8.3f %8.3f %9.4f\n",
        dsp::to_string(s.family), s.application.c_str(), s.unw.db, settings[s.unw_si].cutoff,
        100 * s.unw.loo, s.best.db, s.best_k1, s.best_k2, settings[s.best_si].cutoff,
        100 * s.best.loo, s.opt_k1, s.opt_k2, s.opt.db);
  std::printf("study: %zu clips used, %zu skipped; %.2f s; report %s/report.md\n", used.size(),
              clips.size() - used.size(), took, outdir.c_str());
  return plot_error.empty() ? 0 : 1;
}

}  // namespace kinespec::tools
