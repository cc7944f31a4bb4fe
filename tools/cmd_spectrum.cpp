#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include "commands.hpp"
#include "dsp/spectrum.hpp"
#include "series_file.hpp"

namespace kinespec::tools {

const std::string kSpectrumUsage =
    R"(usage: kinespec spectrum --speed FILE --rate-hz R [--k1 A] [--k2 B] [--psd] [--json]

Computes the one-sided power spectrum (Hann window, zero padding to N_ZP = the smallest power
of two >= max(N, 2048), Heinzel normalisation) of a motion-speed series and its features
q1 = ln(sum P f^k1 df) (motion intensity) and qc = ln(sum curvature f^k2 df) (motion complexity),
as METHOD.md defines them. The series is used as given (no trimming, no filtering).

  --speed FILE   one value per line (blank lines and lines starting with # are skipped)
  --rate-hz R    sample rate of the series in Hz (dt = 1/R)
  --k1 A         frequency weight of q1, real >= 0 (default 0)
  --k2 B         frequency weight of qc, real >= 0 (default 0)
  --psd          also print P(m) per bin (f_hz and P)
  --json         one JSON object with keys n, n_zp, df_hz, q1, qc (and psd with --psd)
)";

int cmd_spectrum(cli::Args& args) {
  const std::string path = args.required("speed");
  const double rate = cli::parse_double(args.required("rate-hz"), "--rate-hz");
  if (rate <= 0) throw cli::UsageError("--rate-hz must be > 0");
  dsp::FeatureWeights w{args.number_or("k1", 0.0), args.number_or("k2", 0.0)};
  if (w.k1 < 0 || w.k2 < 0) throw cli::UsageError("--k1 and --k2 must be >= 0");
  const bool json = args.flag("json");
  const bool with_psd = args.flag("psd");
  args.finish();

  const std::vector<double> v = read_series_file(path);
  if (v.size() < 2) {
    throw std::runtime_error(path + ": " + std::to_string(v.size()) +
                             " value(s); a spectrum needs at least 2");
  }
  dsp::SpectrumAnalyzer an(v.size(), 1.0 / rate, w);
  const dsp::Features f = an.features(v);
  if (!std::isfinite(f.q1) || !std::isfinite(f.qc)) {
    throw std::runtime_error(path +
                             ": the series has no motion (its spectrum is zero), so q1 and "
                             "qc are undefined");
  }
  const auto P = an.psd(v);
  if (json) {
    nlohmann::json j{{"n", v.size()}, {"n_zp", an.n_zp()}, {"df_hz", an.df_hz()}, {"q1", f.q1},
                     {"qc", f.qc},    {"k1", w.k1},        {"k2", w.k2}};
    if (with_psd) j["psd"] = std::vector<double>(P.begin(), P.end());
    std::cout << j.dump() << "\n";
    return 0;
  }
  std::printf(
      "n      %zu\nn_zp   %zu\ndf_hz  %.12g\nk1     %g\nk2     %g\nq1     %.15g\nqc     %.15g\n",
      v.size(), an.n_zp(), an.df_hz(), w.k1, w.k2, f.q1, f.qc);
  if (with_psd) {
    std::printf("# f_hz P\n");
    for (std::size_t m = 0; m < P.size(); ++m)
      std::printf("%.12g %.17g\n", double(m) * an.df_hz(), P[m]);
  }
  return 0;
}

}  // namespace kinespec::tools
