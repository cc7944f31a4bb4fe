// kinespec model: a running node's model, changed while its streams go on. See kModelUsage.
#include <cstdio>
#include <nlohmann/json.hpp>

#include "commands.hpp"
#include "live_options.hpp"
#include "stream/control_client.hpp"
#include "learn/model.hpp"
#include "stream/json_text.hpp"
#include "stream/text.hpp"
#include "learn/teaching.hpp"
#include "stream/transport.hpp"

namespace kinespec::tools {

const std::string kModelUsage =
    std::string(R"(usage: kinespec model load FILE [--node ENDPOINT] [--timeout-s T]
       kinespec model show [--node ENDPOINT] [--json]
       kinespec model rollback [--node ENDPOINT]
       kinespec model example STREAM LABEL | stop STREAM | undo | examples [--node ENDPOINT]
       kinespec model train [--embedding LIST] [--part-weights LIST] [--false-unknown R]
                            [--node ENDPOINT]
       [--curve-server NODE.pub --curve-key MINE.key]

Talks to the control socket of a node run with --control ENDPOINT (default endpoint
tcp://127.0.0.1:45457).
  load FILE       the node labels with the model FILE (from kinespec train) from now on: every
                  stream keeps its filters, windows and sequence, its label smoothing starts
                  again, and each update carries the new model's id (FeatureUpdate.model). The
                  node refuses a model trained with other pipeline settings than its own, and
                  says why. The model before it is kept for rollback.
  show            the model the node labels with and the one before it (id, categories, parts)
  rollback        back to the model before the last load

Live teaching, with a node run with --teach DIR (docs/control.md, "Teaching"):
  example STREAM LABEL  from now on the frames of STREAM are an example of LABEL
  stop STREAM     the example ends; kept in DIR (its frames and its line in the ranges file)
  undo            forget the session's last example
  examples        what is open and kept, and every label's examples in DIR
  train           a model from every example in DIR (saved as DIR/taught-N.json), which the
                  node labels with as soon as it is made; the one before it stays for rollback.
                  Default options: the few-shot ones (docs/teaching.md):
    --embedding LIST      default )" +
                dsp::to_string(learn::few_shot_options({}).parts) + R"(
    --part-weights LIST   default )" +
                dsp::to_string(learn::few_shot_options({}).part_weights) + R"( (a weight of a
                          part that --embedding leaves out is dropped)
    --false-unknown R     default 0.05

  --node ENDPOINT the node's --control endpoint
  --timeout-s T   how long to wait for the node's answer (default 5; train 60)
  --json          show: the node's answer as it is (JSON)

Exit status 1 when the node refuses the command or does not answer in time.
)") +
    kCurveClientHelp;

namespace {
/// A teaching answer for people: the message, the open examples, the labels kept.
void print_teaching(const nlohmann::json& j) {
  if (const auto m = j.value("message", std::string()); !m.empty()) std::printf("%s\n", m.c_str());
  const auto& t = j.at("teaching");
  for (const auto& o : t.at("open"))
    std::printf("open      %s: %s, %.1f s, %llu frames\n",
                o.at("stream").get<std::string>().c_str(), o.at("label").get<std::string>().c_str(),
                o.at("seconds").get<double>(), o.at("frames").get<unsigned long long>());
  for (const auto& [label, l] : t.at("labels").items())
    if (l.is_object())
      std::printf("kept      %s: %d examples, %.1f s\n", label.c_str(), l.at("examples").get<int>(),
                  l.at("seconds").get<double>());
  std::printf("folder    %s\n", t.at("dir").get<std::string>().c_str());
}
}  // namespace

namespace {

/// `train`'s options (read before the command's words: cli::Args wants them first).
struct TrainWords {
  std::string embedding;
  std::optional<std::string> part_weights;
  double false_unknown = -1;
};

/// The request a command line makes (the model's checks the node would make done here first).
std::vector<std::string> model_request(const TrainWords& t, const std::vector<std::string>& pos) {
  const std::string& embedding = t.embedding;
  const std::optional<std::string>& part_weights = t.part_weights;
  const double false_unknown = t.false_unknown;
  const std::string command = pos.empty() ? "" : pos[0];
  if (command == "load") {
    if (pos.size() != 2) throw cli::UsageError("model load takes one FILE");
    std::string text = learn::Model::read_file(pos[1]);
    (void)learn::Model::parse(text, pos[1]);  // what the node would refuse, said here
    return {"load", pos[1], std::move(text)};
  }
  if ((command == "show" || command == "rollback" || command == "undo" ||
       command == "examples") &&
      pos.size() == 1)
    return {command};
  if (command == "example" && pos.size() == 3) return {command, pos[1], pos[2]};
  if (command == "stop" && pos.size() == 2) return {command, pos[1]};
  if (command == "train" && pos.size() == 1) {
    nlohmann::json options = nlohmann::json::object();
    if (!embedding.empty()) options["embedding"] = embedding;
    if (part_weights) {
      (void)dsp::parse_part_weights(*part_weights);  // what the node would refuse, said here
      options["part_weights"] = *part_weights;
    }
    if (false_unknown >= 0) {
      if (!(false_unknown < 1)) throw cli::UsageError("--false-unknown must be in [0, 1)");
      options["false_unknown"] = false_unknown;
    }
    return {command, stream::json_text(options)};
  }
  throw cli::UsageError(
      "expected: kinespec model load FILE | show | rollback | example STREAM LABEL | "
      "stop STREAM | undo | examples | train");
}

/// `show`'s answer as two lines: the model and the one before it.
void print_show(const std::string& answer) {
  const auto j = nlohmann::json::parse(answer);
  for (const char* which : {"model", "previous"}) {
    const auto& m = j.at(which);
    if (m.is_null()) {
      std::printf("%-9s (none)\n", which);
      continue;
    }
    std::string cats;
    for (const auto& c : m.at("categories"))
      cats += (cats.empty() ? "" : ", ") + c.get<std::string>();
    std::printf("%-9s %s: %s (embedding %s, %zu clips)\n", which,
                m.at("id").get<std::string>().c_str(), stream::printable(cats, 1024).c_str(),
                m.at("embedding").get<std::string>().c_str(), m.at("clips").get<std::size_t>());
  }
}

}  // namespace

int cmd_model(cli::Args& args) {
  const std::string node = args.value_or("node", "tcp://127.0.0.1:45457");
  const bool json = args.flag("json");
  const stream::CurveClient curve = parse_curve_client(args);
  const std::optional<double> timeout_given = args.number("timeout-s");
  if (timeout_given && !(*timeout_given > 0)) throw cli::UsageError("--timeout-s must be > 0");
  const TrainWords train{args.value_or("embedding", ""), args.value("part-weights"),
                         args.number_or("false-unknown", -1)};
  const auto pos = args.positionals();
  const std::string command = pos.empty() ? "" : pos[0];
  const double timeout_s = timeout_given ? *timeout_given : command == "train" ? 60.0 : 5.0;
  const std::vector<std::string> request = model_request(train, pos);
  zmq::context_t ctx(1);
  stream::ControlClient client(ctx, node, curve);
  (void)client.send(request, std::chrono::milliseconds(long(timeout_s * 1000)));
  std::optional<stream::ControlClient::Reply> reply;
  while (!(reply = client.poll(std::chrono::milliseconds(1000)))) {
  }
  if (!reply->ok) {
    std::fprintf(stderr, "kinespec model: %s%s\n", reply->answered ? "the node refused it: " : "",
                 stream::printable(reply->text, 4096).c_str());
    return 1;
  }
  const std::string& answer = reply->text;
  if (command == "show" && !json)
    print_show(answer);
  else if (command == "load" || command == "rollback")
    std::printf("the node labels with %s\n", answer.c_str());
  else if (json || command == "show")
    std::printf("%s\n", answer.c_str());
  else
    print_teaching(nlohmann::json::parse(answer));
  return 0;
}

}  // namespace kinespec::tools
