#pragma once
/// \file control.hpp
/// The node's control socket (--control; docs/control.md): a ZeroMQ ROUTER whose REQ clients
/// load a model, show it, roll back, and teach (--teach DIR: examples marked on the live
/// streams, a model trained of them). One command, one answer; a `load` is parsed and a `train`
/// made on a thread of their own and answered when done (neither holds the frames). learn::Model
/// switches are taken kModelSwitchBurst at once and kModelSwitchesPerSecond on average, whoever
/// asks. The receiving thread's; its jobs' threads wake it through `wake_fd` when they are done.

#include <future>
#include <memory>
#include <string>
#include <vector>
#include <zmq.hpp>

#include "learn/teaching.hpp"
#include "model_switch.hpp"
#include "stream/rate_limit.hpp"

namespace kinespec::node {

/// A command to the control socket is at most this long (a model file of many categories).
inline constexpr std::size_t kMaxControlMessageBytes = 64u << 20;
static_assert(kMaxControlMessageBytes > learn::kMaxModelBytes + 4096, "a model fits in a request");

/// learn::Model switches the control socket takes at once, and a second on average (stream::RateLimit).
inline constexpr double kModelSwitchBurst = 4, kModelSwitchesPerSecond = 1;

class ControlServer {
 public:
  /// `socket`: a bound ROUTER; `teach_dir`: "" without teaching; `settings`: the node's, which
  /// a taught model is trained with; `wake_fd`: an eventfd the node's loop polls.
  ControlServer(zmq::socket_t socket, ModelSwitch& models, const learn::PipelineSettings& settings,
                const std::string& teach_dir, int wake_fd);
  ~ControlServer();  // waits for a job under way (its answer goes nowhere)

  [[nodiscard]] zmq::socket_t& socket() noexcept { return socket_; }
  /// The teaching session (--teach), or nullptr: every envelope the node takes is offered to it.
  [[nodiscard]] learn::TeachingSession* teaching() noexcept { return teaching_.get(); }
  /// A few requests (the socket was readable): answered, or taken to a job's thread.
  void serve();
  /// Answers a `load` or `train` whose thread is done (every round).
  void finish_jobs();

 private:
  /// The answer to a request, or "" with `later` set for a job answered when it is done.
  [[nodiscard]] std::string answer(std::vector<zmq::message_t>& req, const std::string& client,
                                   bool& later);
  [[nodiscard]] std::string teach_command(const std::vector<zmq::message_t>& req);
  void start_loading(const std::string& client, std::string name, zmq::message_t text);
  void start_training(const std::string& client, const std::string& options_json);
  void finish_loading();
  void finish_training();
  /// A model switch asked for (load, rollback), or std::runtime_error when they come too often.
  void take_switch();
  [[nodiscard]] std::string switch_limit_text(double wait_s) const;
  void reply(const std::string& client, const std::string& status, const std::string& text);

  zmq::socket_t socket_;
  ModelSwitch& models_;
  learn::PipelineSettings settings_;
  int wake_fd_;
  std::unique_ptr<learn::TeachingSession> teaching_;
  /// A client that loads or rolls back in a loop would have every stream relabelled by two
  /// models in turn (497 switches in 10 s through the dashboard).
  stream::RateLimit switches_{kModelSwitchBurst, kModelSwitchesPerSecond};
  std::future<learn::TaughtModel> training_;  // a `train` under way
  std::string training_client_;              // the ROUTER identity of the one who asked
  std::future<learn::Model> loading_;         // a `load` being parsed
  std::string loading_client_;
};

}  // namespace kinespec::node
