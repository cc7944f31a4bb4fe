#pragma once
/// \file room_state.hpp
/// What the dashboard knows of the room, on its own thread: every performer's last update, its
/// (q1, qc) trace of the last history_s (<= 10 samples a second), its label timeline of the last
/// 5 minutes; the node's status; the category centroids the plane draws; the teaching state.
/// It makes the page's messages (dashboard/protocol.md): the hello a page gets when it opens,
/// the tick it gets 10 times a second.

#include <array>
#include <deque>
#include <map>
#include <nlohmann/json.hpp>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include "kinespec.pb.h"

namespace kinespec::room {

class RoomState {
 public:
  RoomState(std::string node, double history_s) : node_(std::move(node)), history_s_(history_s) {}

  /// An update or a status message that arrived at `t` (seconds since the dashboard started).
  void add(const wire::FeatureUpdate& u, double t);
  void add(const wire::NodeStatus& s, double t);

  /// The page's hello: the last history_s of samples, 5 min of labels, the centroids.
  [[nodiscard]] std::string hello(bool teach) const;
  /// The page's tick at `t`: every performer's state, the samples since the last tick, the
  /// status if a new one came. Ended streams are dropped history_s after they end.
  [[nodiscard]] std::string tick(double t);
  /// Forgets what a tick would send (no page listens).
  void skip_tick(double t);

  std::vector<std::pair<std::string, std::array<double, 2>>> categories;  ///< (name, (q1, qc))
  [[nodiscard]] nlohmann::json categories_json() const;
  nlohmann::json teaching = nullptr;  ///< the node's last teaching state (--control)
  /// The model the node's last status named ("" before one).
  [[nodiscard]] const std::string& model() const noexcept { return status_.model(); }

  static constexpr double kTimelineS = 300;  ///< what a page that opens sees of the labels

 private:
  struct Sample {
    double t, q1, qc;
  };
  /// A stretch of time one label held (the label timeline).
  struct Band {
    double t0, t1;
    std::string label;
  };
  /// What the dashboard keeps of one performer.
  struct PerformerState {
    wire::FeatureUpdate last;
    std::deque<Band> bands;  // the last kTimelineS
    bool ended = false;
    double last_t = 0, ended_t = 0;
    std::uint64_t updates = 0;
    std::deque<Sample> samples;  // <= 10 a second over history_s
    std::vector<Sample> fresh;   // since the last tick
  };
  static nlohmann::json sample_list(const auto& samples);
  void prune(double t);

  std::string node_;
  double history_s_;
  std::map<std::string, PerformerState> performers_;
  /// The status panel: the last status, or over NATS the sum over the nodes heard from in the
  /// last 5 s (streams, frames, drops, the rates; the worst latency).
  [[nodiscard]] nlohmann::json status_json(double t) const;
  /// The nodes' models and previous models (each distinct one, joined by " / ") and their
  /// recordings (the counts summed, failing if one is, each error with its node's name).
  static void add_models_and_recordings(nlohmann::json& st,
                                        std::span<const wire::NodeStatus* const> live);
  wire::NodeStatus status_;  // the last one
  bool fresh_status_ = false;
  double last_heard_t_ = 0;
  /// Each node's last status (by NodeStatus.node: "" for one node over ZeroMQ) and its rate.
  struct NodeSeen {
    wire::NodeStatus status;
    double t = -1, frames_per_s = 0;
  };
  std::map<std::string, NodeSeen> nodes_;
};

}  // namespace kinespec::room
