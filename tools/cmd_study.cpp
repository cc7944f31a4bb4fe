// kinespec study: the offline study of METHOD.md section 6 and beyond it. See kStudyUsage.
// The study itself is learn/study.hpp; this file reads its options, draws the figures and
// prints the summary.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <sstream>
#include <thread>

#include "commands.hpp"
#include "learn/study.hpp"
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

using learn::Study;

struct StudyOptions {
  learn::StudySettings study;
  std::string python;  ///< the figures' interpreter
};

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
  StudyOptions so;
  learn::StudySettings& o = so.study;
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
  so.python = args.value_or("python", "/usr/bin/python3");
  const auto pos = args.positionals();
  if (pos.size() != 1) throw cli::UsageError("expected one DIR");
  o.dir = pos[0];
  return so;
}

/// The figures (tools/study_plots.py from the CSVs). Returns what went wrong, or "".
std::string draw_figures(const StudyOptions& o) {
  const std::string cmd =
      "'" + o.python + "' '" + study_plot_script() + "' '" + o.study.outdir + "' 2>&1";
  std::FILE* pipe = ::popen(cmd.c_str(), "r");
  if (!pipe) return "cannot run " + cmd;
  std::string output;
  char b[512];
  while (std::fgets(b, sizeof b, pipe)) output += b;
  if (::pclose(pipe) != 0) return "figure script failed (" + cmd + "): " + output;
  return "";
}

void print_summary(const learn::StudySettings& o, const Study& study, double took_s) {
  const auto& [clips, grid, summary] = study;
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
  const StudyOptions options = parse_options(args);
  const learn::StudySettings& o = options.study;
  const auto start = std::chrono::steady_clock::now();
  const Study study = learn::run_study(o);
  learn::write_tables(o, study);
  const double took_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  const std::string plot_error = o.plots ? draw_figures(options) : "";
  if (!plot_error.empty()) std::fprintf(stderr, "study: %s\n", plot_error.c_str());
  learn::write_report(o, study, took_s, plot_error);
  print_summary(o, study, took_s);
  return plot_error.empty() ? 0 : 1;
}

}  // namespace kinespec::tools
