#pragma once
/// \file offline_options.hpp
/// The offline pipeline's command-line options (whole clips, any filter family and
/// application), shared by features, positions, replay and study. The live
/// pipeline's (node, train, evaluate) are in live_options.hpp.

#include <optional>
#include <string>

#include "cli.hpp"
#include "dsp/offline_filter.hpp"
#include "dsp/spectrum.hpp"
#include "mocap/feature_input.hpp"

namespace kinespec::tools {

/// --pelvis root|hips (default root).
[[nodiscard]] mocap::PelvisOrientation parse_pelvis(cli::Args& args);

/// --profile FILE for the commands that read clip folders (train, evaluate, study): "" without
/// it; the file is read once here so that its errors name it before any clip is.
[[nodiscard]] std::string parse_profile_file(cli::Args& args);
inline constexpr const char* kProfileFileHelp =
    "  --profile FILE        the joint mapping of every clip (ROLE JOINT a line, as `kinespec\n"
    "                        profile CLIP` prints it) instead of a profile.txt beside the clips\n"
    "                        or the mapping found from the joint names and topology\n";

/// Clip loading options: --rate-hz, --profile, --pelvis.
struct ClipOptions {
  std::optional<double> rate_hz;
  std::string profile_file;
  mocap::PelvisOrientation pelvis = mocap::PelvisOrientation::root_joint;
  static ClipOptions parse(cli::Args& args);
  static constexpr const char* help =
      "  --rate-hz R        frame rate to use instead of the file's (AMC files have none: 120)\n"
      "  --profile FILE     joint mapping file (ROLE JOINT per line) instead of auto-detection\n"
      "  --pelvis MODE      root (root joint orientation, default) | hips (from hip and spine\n"
      "                     positions, what a positions-only stream allows)\n";
};

/// Offline filter and weights: --filter, --application, --order, --cutoff-hz, --ripple-db,
/// --k1, --k2.
struct OfflineOptions {
  dsp::OfflineFilterSpec filter;
  dsp::FeatureWeights weights;
  static OfflineOptions parse(cli::Args& args);
  static constexpr const char* help =
      "  --filter F         gaussian | ideal | butterworth (default) | chebyshev1\n"
      "  --application A    causal | zero-phase | frequency-domain (default: zero-phase for\n"
      "                     butterworth/chebyshev1, frequency-domain for gaussian/ideal)\n"
      "  --order N          IIR order 1..10 (default 4)\n"
      "  --cutoff-hz F      cut-off in Hz (default 6): -3 dB point, Chebyshev I pass-band edge\n"
      "  --ripple-db D      Chebyshev I ripple (default 0.5)\n"
      "  --k1 A --k2 B      frequency weights of q1 and qc, real >= 0 (default 0)\n";
};

}  // namespace kinespec::tools
