#include <algorithm>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <fstream>

#include "study.hpp"

namespace kinespec::learn {

namespace {
namespace fs = std::filesystem;

std::string fmt(double v, int prec = 6) { return study_number(v, prec); }

std::string full(double v) {
  if (!std::isfinite(v)) return "nan";
  char b[40];
  std::snprintf(b, sizeof b, "%.17g", v);
  return b;
}

std::string interval(const dsp::Interval& i, int prec = 3, double scale = 1) {
  std::string s = "[";  // (appended, not "[" + ...: g++ 12 -O3 warns -Wrestrict on that)
  s += fmt(scale * i.lo, prec);
  s += ", ";
  s += fmt(scale * i.hi, prec);
  s += "]";
  return s;
}

std::ofstream open_output(const StudySettings& o, const std::string& name) {
  std::ofstream f(fs::path(o.outdir) / name);
  if (!f) throw std::runtime_error(o.outdir + "/" + name + ": cannot write");
  return f;
}

}  // namespace

void write_tables(const StudySettings& o, const Study& s) {
  const ClipTable& clips = s.clips;
  const Grid& grid = s.grid;
  const std::vector<Summary>& summary = s.summary;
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


namespace {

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

std::string cut_off(const Grid& grid, std::size_t si) {
  return fmt(grid.setting(si).cutoff) + " Hz";
}

/// What was studied, how, and what the numbers mean.
void write_method(std::ostream& r, const StudySettings& o, const ClipTable& clips,
                  double took_s) {
  std::time_t now = std::time(nullptr);
  char date[64];
  std::strftime(date, sizeof date, "%Y-%m-%d %H:%M UTC", std::gmtime(&now));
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
}

/// Per family: without weights, the best integer weights, the real-valued weights.
void write_result_tables(std::ostream& r, const Grid& grid, const std::vector<Summary>& summary) {
  const auto cut = [&](std::size_t si) { return cut_off(grid, si); };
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
}

void write_figures(std::ostream& r, const StudySettings& o, const Grid& grid,
                   const std::vector<Summary>& summary, const std::string& plot_error) {
  const auto cut = [&](std::size_t si) { return cut_off(grid, si); };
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
}

void write_clip_lists(std::ostream& r, const ClipTable& clips) {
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

}  // namespace

void write_report(const StudySettings& o, const Study& s, double took_s,
                  const std::string& plot_error) {
  auto r = open_output(o, "report.md");
  write_method(r, o, s.clips, took_s);
  write_conclusion(r, s.grid, s.clips, s.summary);
  write_result_tables(r, s.grid, s.summary);
  write_figures(r, o, s.grid, s.summary, plot_error);
  write_clip_lists(r, s.clips);
}

}  // namespace kinespec::learn
