// kinespec model: a running node's model, changed while its streams go on. See kModelUsage.
#include <cstdio>
#include <nlohmann/json.hpp>
#include <zmq_addon.hpp>

#include "commands.hpp"
#include "live_options.hpp"
#include "stream/model.hpp"
#include "stream/transport.hpp"

namespace kinespec::tools {

const std::string kModelUsage =
    std::string(R"(usage: kinespec model load FILE [--node ENDPOINT] [--timeout-s T]
       kinespec model show [--node ENDPOINT] [--json]
       kinespec model rollback [--node ENDPOINT]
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

  --node ENDPOINT the node's --control endpoint
  --timeout-s T   how long to wait for the node's answer (default 5)
  --json          show: the node's answer as it is (JSON)

Exit status 1 when the node refuses the command or does not answer in time.
)") +
    kCurveClientHelp;

int cmd_model(cli::Args& args) {
  const std::string node = args.value_or("node", "tcp://127.0.0.1:45457");
  const double timeout_s = args.number_or("timeout-s", 5.0);
  if (!(timeout_s > 0)) throw cli::UsageError("--timeout-s must be > 0");
  const bool json = args.flag("json");
  const stream::CurveClient curve = parse_curve_client(args);
  const auto pos = args.positionals();
  const std::string command = pos.empty() ? "" : pos[0];
  std::vector<std::string> request;
  if (command == "load") {
    if (pos.size() != 2) throw cli::UsageError("model load takes one FILE");
    std::string text = stream::Model::read_file(pos[1]);
    (void)stream::Model::parse(text, pos[1]);  // what the node would refuse, said here
    request = {"load", pos[1], std::move(text)};
  } else if ((command == "show" || command == "rollback") && pos.size() == 1) {
    request = {command};
  } else {
    throw cli::UsageError("expected: kinespec model load FILE | show | rollback");
  }
  zmq::context_t ctx(1);
  zmq::socket_t req(ctx, zmq::socket_type::req);
  req.set(zmq::sockopt::linger, 0);
  stream::make_curve_client(req, curve);
  stream::connect_socket(req, node);
  std::vector<zmq::const_buffer> parts;
  for (const auto& r : request) parts.push_back(zmq::buffer(r));
  (void)zmq::send_multipart(req, parts);
  zmq::pollitem_t item{req.handle(), 0, ZMQ_POLLIN, 0};
  if (zmq::poll(&item, 1, std::chrono::milliseconds(long(timeout_s * 1000))) <= 0) {
    std::fprintf(stderr,
                 "kinespec model: no answer from %s within %g s: is a node running with "
                 "--control %s?%s\n",
                 node.c_str(), timeout_s, node.c_str(),
                 curve.enabled() ? " (with CURVE: is this client's key on its allow-list?)" : "");
    return 1;
  }
  std::vector<zmq::message_t> reply;
  (void)zmq::recv_multipart(req, std::back_inserter(reply));
  if (reply.size() != 2) {
    std::fprintf(stderr, "kinespec model: %s answered with %zu parts, not 2: not a node?\n",
                 node.c_str(), reply.size());
    return 1;
  }
  const std::string status = reply[0].to_string(), answer = reply[1].to_string();
  if (status != "ok") {
    std::fprintf(stderr, "kinespec model: the node refused it: %s\n", answer.c_str());
    return 1;
  }
  if (command == "show") {
    if (json) {
      std::printf("%s\n", answer.c_str());
      return 0;
    }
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
                  m.at("id").get<std::string>().c_str(), cats.c_str(),
                  m.at("embedding").get<std::string>().c_str(), m.at("clips").get<std::size_t>());
    }
  } else {
    std::printf("the node labels with %s\n", answer.c_str());
  }
  return 0;
}

}  // namespace kinespec::tools
