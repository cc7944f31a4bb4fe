#include "offline_options.hpp"

namespace kinespec::tools {

std::string parse_profile_file(cli::Args& args) {
  std::string file = args.value_or("profile", "");
  if (!file.empty()) (void)mocap::read_profile_file(file);
  return file;
}

ClipOptions ClipOptions::parse(cli::Args& args) {
  ClipOptions o;
  o.rate_hz = args.number("rate-hz");
  if (o.rate_hz && *o.rate_hz <= 0) throw cli::UsageError("--rate-hz must be > 0");
  o.profile_file = args.value_or("profile", "");
  o.pelvis = parse_pelvis(args);
  return o;
}

mocap::PelvisOrientation parse_pelvis(cli::Args& args) {
  const std::string pelvis = args.value_or("pelvis", "root");
  if (pelvis == "root") return mocap::PelvisOrientation::root_joint;
  if (pelvis == "hips") return mocap::PelvisOrientation::hips_and_spine;
  throw cli::UsageError("--pelvis: '" + pelvis + "' (expected root or hips)");
}

OfflineOptions OfflineOptions::parse(cli::Args& args) {
  OfflineOptions o;
  o.filter.family = dsp::parse_filter_family(args.value_or("filter", "butterworth"));
  o.filter.application = dsp::parse_filter_application(args.value_or(
      "application", dsp::is_iir(o.filter.family) ? "zero-phase" : "frequency-domain"));
  o.filter.order = static_cast<int>(args.integer_or("order", 4));
  o.filter.cutoff_hz = args.number_or("cutoff-hz", 6.0);
  o.filter.ripple_db = args.number_or("ripple-db", 0.5);
  o.weights = {args.number_or("k1", 0.0), args.number_or("k2", 0.0)};
  if (o.weights.k1 < 0 || o.weights.k2 < 0) throw cli::UsageError("--k1 and --k2 must be >= 0");
  return o;
}

}  // namespace kinespec::tools
