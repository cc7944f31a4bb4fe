// kinespec: the command-line entry point. Dispatches to the subcommands in commands.hpp and is
// the one place where exceptions become messages and exit codes.
#include <cstdio>
#include <exception>
#include <string>
#include <vector>

#include "commands.hpp"
#include "stream/log.hpp"

namespace kt = kinespec::tools;

namespace {
void usage(std::FILE* out) {
  std::fprintf(
      out,
      "usage: kinespec SUBCOMMAND [options]   (kinespec SUBCOMMAND --help for its options)\n\n"
      "kinespec analyses motion capture live: spectral motion features q1 (intensity) and\n"
      "qc (complexity) and the nearest motion category, per performer.\n"
      "kinespec --version (or kinespec SUBCOMMAND --version) prints the version.\n\n"
      "subcommands:\n");
  for (const auto& c : kt::commands()) std::fprintf(out, "  %-10s %s\n", c.name, c.summary);
}
}  // namespace

namespace kinespec::tools {
const std::vector<Command>& commands() {
  static const std::vector<Command> all = {
      {"node", "the live node: ingest frames, publish q1/qc and labels per performer", cmd_node,
       &kNodeUsage},
      {"subscribe", "show a node's live features and labels (table or JSON lines)", cmd_subscribe,
       &kSubscribeUsage},
      {"dashboard", "live browser dashboard and OSC out for a node's performers", cmd_dashboard,
       &kDashboardUsage},
      {"train", "learn the category model from labelled clips", cmd_train, &kTrainUsage},
      {"evaluate", "score the labels on labelled clips (a model, or cross-validation)",
       cmd_evaluate, &kEvaluateUsage},
      {"report", "what happened when in a recorded rehearsal: time per label, q1/qc, a timeline",
       cmd_report, &kReportUsage},
      {"study", "the offline study: filters x cut-offs x weights -> DB index, report, figures",
       cmd_study, &kStudyUsage},
      {"design", "print the second-order sections of a Butterworth / Chebyshev I low-pass",
       cmd_design, &kDesignUsage},
      {"spectrum", "PSD, q1 and qc of a motion-speed series", cmd_spectrum, &kSpectrumUsage},
      {"features", "q1 and qc of mocap clips (BVH, ASF/AMC), offline", cmd_features,
       &kFeaturesUsage},
      {"positions", "world joint positions of a clip (forward kinematics)", cmd_positions,
       &kPositionsUsage},
      {"profile", "the skeleton mapping found for a clip, and why, as a --profile file",
       cmd_profile, &kProfileUsage},
      {"model", "a running node's model: load a new one while its streams go on, show, roll back",
       cmd_model, &kModelUsage},
      {"bridge", "a capture system's live skeletons (Qualisys QTM, OptiTrack NatNet) as streams",
       cmd_bridge, &kBridgeUsage},
      {"replay", "stream clips / recordings as if live (UDP or ZeroMQ)", cmd_replay, &kReplayUsage},
      {"record", "record received streams to a .kspec file", cmd_record, &kRecordUsage},
      {"keygen", "keys for signed UDP (--udp-key) and ZeroMQ CURVE (--curve)", cmd_keygen,
       &kKeygenUsage},
      {"generate", "write a synthetic BVH clip (walk, sway, punch, run, still)", cmd_generate,
       &kGenerateUsage},
  };
  return all;
}
}  // namespace kinespec::tools

int main(int argc, char** argv) {
  // protobuf's own log lines (one per bad string in a damaged recording or datagram) go through
  // kinespec's once-per-kind log, for every command, not only the node
  kinespec::stream::route_protobuf_log();
  if (argc < 2) {
    usage(stderr);
    return 2;
  }
  const std::string sub = argv[1];
  if (sub == "--help" || sub == "-h" || sub == "help") {
    usage(stdout);
    return 0;
  }
  if (sub == "--version") {
    std::printf("kinespec %s\n", KINESPEC_VERSION);
    return 0;
  }
  for (const auto& c : kt::commands()) {
    if (sub != c.name) continue;
    kinespec::cli::Args args(std::vector<std::string>(argv + 2, argv + argc));
    if (args.help()) {
      std::fputs(c.help->c_str(), stdout);
      return 0;
    }
    if (args.flag("version")) {
      std::printf("kinespec %s %s\n", c.name, KINESPEC_VERSION);
      return 0;
    }
    try {
      return c.run(args);
    } catch (const kinespec::cli::UsageError& e) {
      std::fprintf(stderr, "kinespec %s: %s (see kinespec %s --help)\n", c.name, e.what(), c.name);
      return 2;
    } catch (const std::invalid_argument& e) {
      std::fprintf(stderr, "kinespec %s: invalid argument: %s\n", c.name, e.what());
      return 2;
    } catch (const std::exception& e) {
      std::fprintf(stderr, "kinespec %s: error: %s\n", c.name, e.what());
      return 1;
    }
  }
  std::fprintf(stderr, "kinespec: unknown subcommand '%s'\n\n", sub.c_str());
  usage(stderr);
  return 2;
}
