#include <cmath>
#include <cstdio>
#include <iostream>
#include <nlohmann/json.hpp>

#include "commands.hpp"
#include "dsp/filter_design.hpp"

namespace kinespec::tools {

const std::string kDesignUsage =
    R"(usage: kinespec design --filter butterworth|chebyshev1 --order N --cutoff-hz F
                       --rate-hz R [--ripple-db D] [--json]

Designs a causal low-pass IIR filter as cascaded second-order sections (the same design as
scipy.signal.butter / cheby1 with output='sos') and prints the sections, one per row in scipy's
layout b0 b1 b2 a0 a1 a2, and the gain at the cut-off.

  --filter K      butterworth (cut-off = -3 dB point) or chebyshev1 (cut-off = pass-band edge)
  --order N       1..10 (default 4)
  --cutoff-hz F   0 < F < R/2
  --rate-hz R     sample rate in Hz, > 0
  --ripple-db D   Chebyshev I pass-band ripple in dB, (0, 40] (default 0.5)
  --json          print one JSON object {"sos": [[b0,b1,b2,a0,a1,a2],...], "gain_at_cutoff": g}
)";

int cmd_design(cli::Args& args) {
  dsp::FilterSpec spec;
  spec.kind = dsp::parse_filter_kind(args.required("filter"));
  spec.order = static_cast<int>(args.integer_or("order", 4));
  spec.cutoff_hz = cli::parse_double(args.required("cutoff-hz"), "--cutoff-hz");
  spec.sample_rate_hz = cli::parse_double(args.required("rate-hz"), "--rate-hz");
  spec.ripple_db = args.number_or("ripple-db", 0.5);
  const bool json = args.flag("json");
  args.finish();

  const dsp::Sos sos = dsp::design(spec);
  const double g = std::abs(dsp::frequency_response(sos, spec.cutoff_hz, spec.sample_rate_hz));
  if (json) {
    nlohmann::json rows = nlohmann::json::array();
    for (const auto& q : sos.sections) rows.push_back({q.b0, q.b1, q.b2, 1.0, q.a1, q.a2});
    std::cout << nlohmann::json{{"sos", rows}, {"gain_at_cutoff", g}}.dump() << "\n";
    return 0;
  }
  std::printf("%s low-pass, order %d, cut-off %g Hz, sample rate %g Hz", dsp::to_string(spec.kind),
              spec.order, spec.cutoff_hz, spec.sample_rate_hz);
  if (spec.kind == dsp::FilterKind::chebyshev1) std::printf(", ripple %g dB", spec.ripple_db);
  std::printf("\n%-24s %-24s %-24s %-4s %-24s %-24s\n", "b0", "b1", "b2", "a0", "a1", "a2");
  for (const auto& q : sos.sections) {
    std::printf("%-24.17g %-24.17g %-24.17g %-4d %-24.17g %-24.17g\n", q.b0, q.b1, q.b2, 1, q.a1,
                q.a2);
  }
  std::printf("gain at cut-off: %.12g (%.6f dB)\n", g, 20.0 * std::log10(g));
  return 0;
}

}  // namespace kinespec::tools
