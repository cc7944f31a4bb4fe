#include "bridge_loop.hpp"

#include <map>
#include <thread>

#include "capture_clock.hpp"
#include "frame_order.hpp"
#include "stream/log.hpp"
#include "stream_ids.hpp"

namespace kinespec::bridge {

namespace {

using stream::log;
using stream::LogLevel;

/// Waits kReconnectPeriod (or until `stop`), the status line going on meanwhile.
void pause(Sender& out, const std::atomic<bool>& stop) {
  const auto until = std::chrono::steady_clock::now() + kReconnectPeriod;
  while (!stop.load() && std::chrono::steady_clock::now() < until) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    out.report();
  }
}

/// One session's streams, made from the definitions (throws std::invalid_argument on a
/// skeleton a stream cannot be made of).
std::vector<BridgedSkeleton> skeletons_of(const Definitions& d, const BridgeOptions& o) {
  const std::uint32_t session = random_session();
  std::vector<BridgedSkeleton> out;
  std::map<std::string, std::string> names;  // stream id -> the skeleton that has it
  for (const auto& s : d.skeletons) {
    out.push_back({SkeletonStream(stream_id_of(o.id_prefix, s.name), session, d.rate_hz,
                                  d.source + " skeleton " + s.name, s.segments, d.axes)});
    auto& b = out.back();
    if (o.body_height_m > 0) b.stream.set_body_height(o.body_height_m);
    b.stream.set_local(d.local);
    const std::string& id = b.stream.info().stream_id;
    if (out.size() > kMaxSkeletons) {
      b.refused = true;
      if (out.size() == kMaxSkeletons + 1)
        log(LogLevel::warn, "bridge: " + std::to_string(d.skeletons.size()) +
                                " skeletons defined; only the first " +
                                std::to_string(kMaxSkeletons) + " are sent");
    } else if (const auto [it, fresh] = names.emplace(id, s.name); !fresh) {
      b.refused = true;  // two skeletons would be one stream and fight over it
      log(LogLevel::warn, "bridge: skeletons '" + it->second + "' and '" + s.name +
                              "' both make stream " + id + ": only the first is sent (rename one)");
    }
  }
  return out;
}

/// Frames of one connection into the streams.
class Session {
 public:
  Session(Sender& out, std::vector<BridgedSkeleton> performers, double rate_hz)
      : out_(out),
        performers_(std::move(performers)),
        order_(rate_hz, std::chrono::duration<double>(kSilence).count()) {}

  void frame(const SystemFrame& f) {
    const std::uint64_t before = order_.last();
    switch (order_.next(f.number)) {
      case FrameOrder::Verdict::drop:
        if (out_.counters().out_of_order++ == 0)
          log(LogLevel::warn, "bridge: frame " + std::to_string(f.number) + " came after frame " +
                                  std::to_string(before) +
                                  " (swapped on the way, or numbers that go back and forth): "
                                  "dropped; further ones are counted (status line)");
        return;
      case FrameOrder::Verdict::new_session: {
        log(LogLevel::info, "bridge: frame numbers went back and stayed back (" +
                                std::to_string(before) + " -> " + std::to_string(f.number) +
                                "; the system restarted its measurement?): a new session");
        const std::uint32_t session = random_session();
        for (auto& p : performers_) {
          p.stream.set_session(session);
          p.described = false;
        }
        clock_.reset();
        break;
      }
      case FrameOrder::Verdict::take:
        break;
    }
    last_frame_ = std::chrono::steady_clock::now();
    ++frames_;
    const std::uint64_t capture_ns =
        f.system_ns ? clock_.local(*f.system_ns, f.arrived_ns) : f.arrived_ns;
    for (const auto& s : f.skeletons)
      if (s.skeleton < performers_.size() && !s.segments.empty() &&
          !performers_[s.skeleton].refused)
        out_.send(performers_[s.skeleton], s.segments, f.number, capture_ns, f.arrived_ns);
  }
  /// Whether no frame came for kSilence (since the session started, or since the last one).
  [[nodiscard]] bool silent() const {
    return std::chrono::steady_clock::now() - last_frame_ > kSilence;
  }
  [[nodiscard]] std::uint64_t frames() const noexcept { return frames_; }

 private:
  Sender& out_;
  std::vector<BridgedSkeleton> performers_;
  CaptureClock clock_;
  FrameOrder order_;
  std::chrono::steady_clock::time_point last_frame_ = std::chrono::steady_clock::now();
  std::uint64_t frames_ = 0;
};

}  // namespace

void run_bridge(CaptureSystem& system, const BridgeOptions& options, stream::Sink& sink,
                const std::atomic<bool>& stop,
                const std::function<void(const BridgeCounters&)>& status) {
  Sender out(sink, options.status_interval_s, status);
  const std::string where = system.where();
  bool reported_outage = false, reported_silence = false;
  while (!stop.load()) {
    std::string why;
    std::optional<Session> session;
    if (auto defs = system.open(stop, why)) {
      try {
        session.emplace(out, skeletons_of(*defs, options), defs->rate_hz);
        ++out.counters().connections;
        out.counters().skeletons = std::uint32_t(defs->skeletons.size());
        log(LogLevel::info, "bridge: " + defs->summary + ", streaming");
        reported_outage = false;
      } catch (const std::exception& e) {
        why = e.what();
      }
    }
    if (stop.load()) break;
    if (!session) {
      if (!reported_outage)
        log(LogLevel::warn, "bridge: " + where + ": " + why + "; trying again every second");
      reported_outage = true;
      pause(out, stop);
      continue;
    }
    const auto on_frame = [&](const SystemFrame& f) { session->frame(f); };
    bool silent = false;
    while (!stop.load() && system.read(out, on_frame, why)) {
      out.report();
      if ((silent = session->silent())) {
        why = "no frame for " + std::to_string(kSilence.count()) + " s";
        break;
      }
    }
    // a server that stays silent (open, not measuring) is logged once, not every 3 s
    const bool again_silent = silent && session->frames() == 0 && reported_silence;
    reported_silence = silent;
    if (!stop.load() && !again_silent)
      log(LogLevel::warn, "bridge: " + why + " (" + where + "); connecting again");
  }
  out.report(true);
}

}  // namespace kinespec::bridge
