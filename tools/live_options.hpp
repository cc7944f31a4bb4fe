#pragma once
/// \file live_options.hpp
/// The live pipeline's command-line options (causal IIR, sliding window), shared by `node`,
/// `train` and `evaluate` so that a model and the node that uses it are configured with the
/// same words; and the CURVE client options of the tools that connect to a node. The offline
/// pipeline's options are in offline_options.hpp.
#include "cli.hpp"
#include "stream/curve.hpp"
#include "learn/performer.hpp"

namespace kinespec::tools {

learn::PipelineSettings parse_pipeline(cli::Args& args);

/// --curve-server FILE.pub --curve-key FILE.key of the tools that connect to a node's ZeroMQ
/// sockets (subscribe, dashboard, replay --zmq): both or neither.
stream::CurveClient parse_curve_client(cli::Args& args);

inline constexpr const char* kCurveClientHelp =
    "  --curve-server FILE   the node's CURVE public key (its BASE.pub), for a node run with\n"
    "                        --curve-key; needs --curve-key\n"
    "  --curve-key FILE      this client's secret key (kinespec keygen --curve); its .pub must\n"
    "                        be on the node's --curve-allow list\n";

inline constexpr const char* kPipelineHelp =
    "  --filter K            butterworth (default) | chebyshev1: causal IIR low-pass per "
    "coordinate\n"
    "  --order N             1..10 (default 4)\n"
    "  --cutoff-hz F         cut-off in Hz (default 6): -3 dB point, Chebyshev pass-band edge\n"
    "  --ripple-db D         Chebyshev I ripple (default 0.5)\n"
    "  --window-s W          sliding window in seconds (default 2)\n"
    "  --hop N               a feature update every N frames (default 1: every frame)\n"
    "  --k1 A --k2 B         frequency weights of q1, qc (default 1 1)\n"
    "  --max-bridge-s G      interpolate over gaps up to G seconds; longer ones restart the "
    "window\n"
    "                        (default 0.1)\n"
    "  --min-fill F          no label until the window is F full, 0..1 (default 0.5)\n";

}  // namespace kinespec::tools
