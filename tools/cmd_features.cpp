#include <cstdio>
#include <iostream>
#include <nlohmann/json.hpp>

#include "clip_arg.hpp"
#include "commands.hpp"
#include "dsp/clip_features.hpp"
#include "offline_options.hpp"
#include "series_file.hpp"

namespace kinespec::tools {

const std::string kFeaturesUsage =
    std::string(R"(usage: kinespec features CLIP[@RATE]... [options] [--json] [--dump-speed FILE]

The offline pipeline of METHOD.md per clip (BVH, or CMU AMC with its ASF beside it): forward
kinematics, the 16 major joints in the pelvis frame divided by the neutral-pose body height,
low-pass filter per coordinate, motion speed, stationary trimming (0.75 x mean), Hann-windowed
PSD, q1 (intensity) and qc (complexity). A clip's frame rate is CLIP@RATE's, else --rate-hz,
else the one a MANIFEST.tsv beside its category folder lists for it, else the file's.

)") +
    ClipOptions::help + OfflineOptions::help +
    R"(  --no-trim          use the whole speed series (no stationary trimming)
  --json             one JSON object per clip per line: clip, q1, qc, frames_used, rate_hz,
                     skeleton, frames, body_height
  --dump-speed FILE  write v(n) of the (last) clip, one value per line (before trimming)

A clip that cannot be read is reported on stderr and the others are still processed; the exit
status is then 1.
)";

int cmd_features(cli::Args& args) {
  const ClipOptions co = ClipOptions::parse(args);
  const OfflineOptions oo = OfflineOptions::parse(args);
  const bool json = args.flag("json");
  const bool no_trim = args.flag("no-trim");
  const std::string dump = args.value_or("dump-speed", "");
  const auto clips = args.positionals();
  if (clips.empty()) throw cli::UsageError("no clip given");
  int status = 0;
  if (!json)
    std::printf("%-40s %-12s %7s %9s %8s %14s %14s\n", "clip", "skeleton", "rate_hz", "frames",
                "used", "q1", "qc");
  for (const auto& arg : clips) {
    const std::string& path = arg;
    try {
      const ClipArg ca = parse_clip_arg(arg);
      const auto lc = mocap::load_clip(ca.path, clip_rate_hz(ca, co.rate_hz), co.profile_file);
      const auto in = mocap::feature_input(lc, co.pelvis);
      const auto cs =
          dsp::clip_spectrum(in.channels, dsp::kFeatureChannels, in.rate_hz, oo.filter, !no_trim);
      const auto f = cs.features(oo.weights);
      if (!dump.empty()) write_series_file(dump, cs.speed);
      if (json) {
        nlohmann::json j{{"clip", path},
                         {"q1", f.q1},
                         {"qc", f.qc},
                         {"frames_used", cs.used.size()},
                         {"frames", in.frames},
                         {"rate_hz", in.rate_hz},
                         {"skeleton", in.profile.name},
                         {"body_height", in.body_height}};
        std::cout << j.dump() << "\n";
      } else {
        std::printf("%-40s %-12s %7.3g %9zu %8zu %14.9f %14.9f\n", path.c_str(),
                    in.profile.name.c_str(), in.rate_hz, in.frames, cs.used.size(), f.q1, f.qc);
      }
    } catch (const std::exception& e) {
      std::fprintf(stderr, "kinespec features: %s\n", e.what());
      status = 1;
    }
  }
  return status;
}

}  // namespace kinespec::tools
