#include "control.hpp"

#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <array>
#include <chrono>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <zmq_addon.hpp>

#include "stream/json_text.hpp"
#include "stream/log.hpp"
#include "stream/text.hpp"
#include "stream/transport.hpp"

namespace kinespec::node {

using steady = std::chrono::steady_clock;
using stream::log;
using stream::LogLevel;

namespace {

nlohmann::json describe_model(const learn::Model& m) {
  nlohmann::json centroids = nlohmann::json::array();
  for (std::size_t i = 0; i < m.categories() && i < m.feature_centroids.size(); ++i)
    centroids.push_back({{"name", m.classifier.names[i]},
                         {"q1", m.feature_centroids[i][0]},
                         {"qc", m.feature_centroids[i][1]}});
  return {{"id", m.id},
          {"categories", m.classifier.names},
          {"centroids", centroids},
          {"embedding", dsp::to_string(m.parts)},
          {"clips", m.clips.size()},
          {"trained_with", m.trained_with}};
}

std::string teaching_answer(const std::string& message, const learn::TeachingSession& t,
                            nlohmann::json extra = nlohmann::json::object()) {
  extra["message"] = message;
  extra["teaching"] = nlohmann::json::parse(t.state_json(stream::now_ns()));
  return stream::json_text(extra);
}

/// Runs `work` on a thread of its own, below the analysis (on a machine of two cores the
/// streams keep their share), and wakes the node's loop when it is done.
template <class F>
auto off_the_receiving_thread(int wake_fd, F work) {
  return std::async(std::launch::async, [work = std::move(work), wake_fd]() mutable {
    (void)::setpriority(PRIO_PROCESS, static_cast<id_t>(::syscall(SYS_gettid)), 10);
    struct Wake {
      int fd;
      ~Wake() {
        const std::uint64_t one = 1;
        (void)!::write(fd, &one, sizeof one);
      }
    } wake{wake_fd};
    return work();
  });
}

/// Whether a job's result is there (without waiting).
template <class T>
bool done(const std::future<T>& f) {
  return f.valid() && f.wait_for(std::chrono::seconds(0)) == std::future_status::ready;
}

}  // namespace

ControlServer::ControlServer(zmq::socket_t socket, ModelSwitch& models,
                             const learn::PipelineSettings& settings, const std::string& teach_dir,
                             int wake_fd)
    : socket_(std::move(socket)), models_(models), settings_(settings), wake_fd_(wake_fd) {
  if (!teach_dir.empty()) {
    teaching_ = std::make_unique<learn::TeachingSession>(teach_dir);
    log(LogLevel::info, "node: teaching session " + teaching_->recording_path());
  }
}

ControlServer::~ControlServer() {
  if (training_.valid()) training_.wait();
  if (loading_.valid()) loading_.wait();
}

void ControlServer::reply(const std::string& client, const std::string& status,
                          const std::string& text) {
  // A ROUTER's answer to a REQ client: its identity, the empty delimiter, status, text.
  std::array<zmq::const_buffer, 4> parts{zmq::buffer(client), zmq::const_buffer(nullptr, 0),
                                         zmq::buffer(status), zmq::buffer(text)};
  (void)zmq::send_multipart(socket_, parts, zmq::send_flags::dontwait);
}

std::string ControlServer::switch_limit_text(double wait_s) const {
  char b[200];
  std::snprintf(b, sizeof b,
                "model switches are limited to %.0f at once and %.0f a second: the next one in "
                "%.1f s",
                switches_.burst(), switches_.per_s(), wait_s);
  return b;
}

void ControlServer::take_switch() {
  const auto now = steady::now();
  if (!switches_.try_take(now)) throw std::runtime_error(switch_limit_text(switches_.wait_s(now)));
}

void ControlServer::serve() {
  // A few requests a round (each client has at most one outstanding: REQ), so a burst of
  // clients does not hold up the frames.
  for (int n = 0; n < 8; ++n) {
    std::vector<zmq::message_t> req;
    if (!zmq::recv_multipart(socket_, std::back_inserter(req), zmq::recv_flags::dontwait)) return;
    // [identity, "", command, ...] from a REQ socket; anything else has no one to answer
    if (req.size() < 3 || req[1].size() != 0) continue;
    const std::string client = req[0].to_string();
    std::string status = "ok", text;
    bool later = false;
    try {
      text = answer(req, client, later);
    } catch (const std::exception& e) {
      status = "error";
      text = e.what();
      log(LogLevel::warn, std::string("node: control command refused: ") + e.what());
    }
    if (!later) reply(client, status, text);
  }
}

std::string ControlServer::answer(std::vector<zmq::message_t>& req, const std::string& client,
                                  bool& later) {
  const std::string command = req[2].to_string();
  const std::size_t parts = req.size() - 2;
  if ((command == "load" && parts == 3) || (command == "rollback" && parts == 1)) take_switch();
  if (command == "load" && parts == 3) {
    start_loading(client, req[3].to_string(), std::move(req[4]));
    later = true;  // answered when it is read
    return "";
  }
  if (command == "rollback" && parts == 1) return models_.roll_back();
  if (command == "show" && parts == 1)
    return stream::json_text(
        {{"model", describe_model(*models_.current())},
         {"previous", models_.previous() ? describe_model(*models_.previous()) : nullptr},
         {"teaching", teaching_ != nullptr}});
  if (command == "train" && parts <= 2) {
    start_training(client, parts == 2 ? req[3].to_string() : "");
    later = true;  // answered when it is done
    return "";
  }
  return teach_command(req);
}

std::string ControlServer::teach_command(const std::vector<zmq::message_t>& req) {
  const std::string command = req[2].to_string();
  const std::size_t parts = req.size() - 2;
  const bool known = (command == "example" && parts == 3) || (command == "stop" && parts == 2) ||
                     (command == "undo" && parts == 1) || (command == "examples" && parts == 1);
  if (!known)
    throw std::runtime_error("'" + stream::printable(command) + "' with " +
                             std::to_string(parts) +
                             " parts is no command (load NAME JSON, show, rollback, example "
                             "STREAM LABEL, stop STREAM, undo, examples, train [OPTIONS])");
  if (!teaching_)
    throw std::runtime_error("'" + command +
                             "' needs a node started with --teach DIR (a session folder)");
  learn::TeachingSession& t = *teaching_;
  if (command == "example") {
    const std::string stream = req[3].to_string(), label = req[4].to_string();
    t.start(stream, label);
    return teaching_answer("recording an example of " + label + " on " + stream, t);
  }
  if (command == "stop") {
    const learn::Example e = t.stop(req[3].to_string());
    char b[160];
    std::snprintf(b, sizeof b, "kept an example of %s on %s: %.1f s, %llu frames", e.label.c_str(),
                  e.stream.c_str(), e.end_s - e.start_s, static_cast<unsigned long long>(e.frames));
    return teaching_answer(b, t);
  }
  if (command == "undo") {
    const learn::Example e = t.undo();
    return teaching_answer("forgot the example of " + e.label + " on " + e.stream, t);
  }
  return teaching_answer("", t);
}

void ControlServer::start_loading(const std::string& client, std::string name,
                                  zmq::message_t text) {
  if (loading_.valid()) throw std::runtime_error("a model is being read already");
  loading_client_ = client;
  // Off the receiving thread: a model of tens of MB takes a second or two to parse, which
  // would hold every stream's frames (updates paused 1.5 s for a 61 MB one)
  loading_ = off_the_receiving_thread(
      wake_fd_, [name = std::move(name), text = std::move(text)] {
        return learn::Model::parse(text.to_string_view(), name);
      });
}

namespace {
/// The options of a `train` request (JSON), over the few-shot ones.
learn::ModelOptions train_options(const learn::PipelineSettings& settings,
                                  const std::string& options_json) {
  learn::ModelOptions options = learn::few_shot_options(settings);
  if (options_json.empty()) return options;
  const auto j = nlohmann::json::parse(options_json, nullptr, false);
  if (!j.is_object()) throw std::runtime_error("train: the options are not a JSON object");
  for (const auto& [key, value] : j.items()) {
    if (key == "embedding" && value.is_string()) {
      options.parts = dsp::parse_embedding_parts(value.get<std::string>());
      std::erase_if(options.part_weights, [&](const dsp::PartWeight& w) {  // (keys in order)
        return dsp::unheld_weight(options.parts, {w}).has_value();
      });
    } else if (key == "part_weights" && value.is_string()) {
      options.part_weights = dsp::parse_part_weights(value.get<std::string>());
    } else if (key == "false_unknown" && value.is_number() && value.get<double>() >= 0 &&
               value.get<double>() < 1) {
      options.false_unknown = value.get<double>();
    } else {
      throw std::runtime_error("train: option '" + stream::printable(key) +
                               "' is none (embedding: \"a,b\", part_weights: \"a=0.4\", "
                               "false_unknown: 0..1)");
    }
  }
  if (const auto part = dsp::unheld_weight(options.parts, options.part_weights))
    throw std::runtime_error("train: part_weights weighs " + std::string(dsp::to_string(*part)) +
                             ", which the embedding does not hold");
  return options;
}
}  // namespace

void ControlServer::start_training(const std::string& client, const std::string& options_json) {
  if (!teaching_) throw std::runtime_error("'train' needs a node started with --teach DIR");
  if (training_.valid()) throw std::runtime_error("a training is under way already");
  if (const double wait = switches_.wait_s(steady::now()); wait > 0)
    throw std::runtime_error(switch_limit_text(wait));
  const learn::ModelOptions options = train_options(settings_, options_json);
  teaching_->flush();  // every example's frames on disk before the thread reads them
  training_client_ = client;
  training_ = off_the_receiving_thread(wake_fd_, [dir = teaching_->dir(), options] {
    return learn::train_from_folder(dir, options);
  });
}

void ControlServer::finish_jobs() {
  if (done(training_)) finish_training();
  if (done(loading_)) finish_loading();
}

void ControlServer::finish_loading() {
  std::string status = "ok", text;
  try {
    text = models_.use(loading_.get());
  } catch (const std::exception& e) {
    status = "error";
    text = e.what();
    log(LogLevel::warn, std::string("node: control command refused: ") + e.what());
  }
  loading_ = {};
  reply(loading_client_, status, text);
}

void ControlServer::finish_training() {
  std::string status = "ok", text;
  try {
    learn::TaughtModel taught = training_.get();
    switches_.take(steady::now());  // (asked for when the training started: it is made)
    const std::string id = models_.use(std::move(taught.model));
    char b[200];
    std::snprintf(b, sizeof b, "labelling with %s (from %zu examples, trained in %.2f s)",
                  id.c_str(), taught.examples, taught.seconds);
    text = teaching_answer(b, *teaching_,
                           {{"model", id},
                            {"path", taught.path},
                            {"examples", taught.examples},
                            {"train_s", taught.seconds}});
  } catch (const std::exception& e) {
    status = "error";
    text = std::string("train: ") + e.what();
    log(LogLevel::warn, "node: " + text);
  }
  training_ = {};
  reply(training_client_, status, text);
}

}  // namespace kinespec::node
