#include "live_options.hpp"

namespace kinespec::tools {

learn::PipelineSettings parse_pipeline(cli::Args& args) {
  learn::PipelineSettings s;
  s.filter = dsp::parse_filter_kind(args.value_or("filter", "butterworth"));
  s.order = int(args.integer_or("order", s.order));
  s.cutoff_hz = args.number_or("cutoff-hz", s.cutoff_hz);
  s.ripple_db = args.number_or("ripple-db", s.ripple_db);
  s.window_s = args.number_or("window-s", s.window_s);
  const auto hop = args.integer_or("hop", 1);
  if (hop < 1) throw cli::UsageError("--hop must be >= 1");
  s.hop_frames = unsigned(hop);
  s.weights = {args.number_or("k1", s.weights.k1), args.number_or("k2", s.weights.k2)};
  s.max_bridge_s = args.number_or("max-bridge-s", s.max_bridge_s);
  s.min_fill = args.number_or("min-fill", s.min_fill);
  s.validate();
  return s;
}

stream::CurveClient parse_curve_client(cli::Args& args) {
  const auto server = args.value("curve-server");
  const auto key = args.value("curve-key");
  if (bool(server) != bool(key))
    throw cli::UsageError("--curve-server and --curve-key go together");
  if (!server) return {};
  return stream::CurveClient::load(*server, *key);
}

}  // namespace kinespec::tools
