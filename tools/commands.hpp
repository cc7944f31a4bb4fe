#pragma once
/// \file commands.hpp
/// The kinespec subcommands. Each takes the arguments after its name and returns the exit status
/// (0 ok, 1 runtime failure such as a bad input file, 2 usage error); they throw cli::UsageError
/// for usage mistakes and std::exception for other failures, which main() reports.

#include <string>
#include <vector>

#include "cli.hpp"

namespace kinespec::tools {

struct Command {
  const char* name;
  const char* summary;
  int (*run)(cli::Args&);
  const std::string* help;  ///< what `kinespec NAME --help` prints (main() handles --help)
};

int cmd_design(cli::Args& args);
int cmd_spectrum(cli::Args& args);
int cmd_features(cli::Args& args);
int cmd_positions(cli::Args& args);
int cmd_replay(cli::Args& args);
int cmd_record(cli::Args& args);
int cmd_generate(cli::Args& args);
int cmd_node(cli::Args& args);
int cmd_train(cli::Args& args);
int cmd_evaluate(cli::Args& args);
int cmd_dashboard(cli::Args& args);
int cmd_subscribe(cli::Args& args);
int cmd_study(cli::Args& args);
int cmd_keygen(cli::Args& args);
int cmd_bridge(cli::Args& args);
int cmd_profile(cli::Args& args);
int cmd_model(cli::Args& args);
int cmd_report(cli::Args& args);

/// Each subcommand's --help text.
extern const std::string kDashboardUsage;
extern const std::string kDesignUsage;
extern const std::string kEvaluateUsage;
extern const std::string kFeaturesUsage;
extern const std::string kGenerateUsage;
extern const std::string kKeygenUsage;
extern const std::string kNodeUsage;
extern const std::string kPositionsUsage;
extern const std::string kRecordUsage;
extern const std::string kReplayUsage;
extern const std::string kSpectrumUsage;
extern const std::string kSubscribeUsage;
extern const std::string kTrainUsage;
extern const std::string kStudyUsage;
extern const std::string kBridgeUsage;
extern const std::string kProfileUsage;
extern const std::string kModelUsage;
extern const std::string kReportUsage;

/// Every subcommand, in the order `kinespec --help` lists them.
const std::vector<Command>& commands();

}  // namespace kinespec::tools
