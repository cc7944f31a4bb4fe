#include "replay.hpp"

#include <sys/prctl.h>

#include <algorithm>
#include <chrono>
#include <random>
#include <stdexcept>
#include <thread>

namespace kinespec::stream {

StreamInfo describe_clip(const mocap::LoadedClip& lc, const std::string& id,
                         std::uint32_t session) {
  StreamInfo s;
  s.stream_id = id;
  s.session = session;
  for (const auto& j : lc.clip.skeleton.joints) {
    s.joint_names.push_back(j.name);
    s.parents.push_back(j.parent);
  }
  s.units = lc.clip.units;
  s.up_axis = wire::UP_Y;
  s.rate_hz = lc.clip.rate_hz();
  s.source = lc.clip.source;
  s.body_height = lc.body_height;
  s.skeleton_profile = lc.profile.name;
  // the mapping itself: a --profile file's or an automatic one, which the node cannot redo
  const auto roles = mocap::role_joints(lc.profile);
  s.profile_joints.assign(roles.begin(), roles.end());
  return s;
}

namespace {

std::uint32_t random_session() {
  std::random_device rd;
  return std::uniform_int_distribution<std::uint32_t>(1, 0xffffffffu)(rd);
}

class ClipTrack final : public Track {
 public:
  ClipTrack(const mocap::LoadedClip& lc, const std::string& id, bool loop)
      : id_(id), loop_(loop), frames_(lc.clip.frames), rate_(lc.clip.rate_hz()) {
    info_ = describe_clip(lc, id, random_session());
    mocap::Pose pose;
    std::vector<float> xyz;
    std::array<float, 4> q{};
    for (std::size_t f = 0; f < frames_; ++f) {
      mocap::world_frame(lc, f, pose, xyz, q);
      positions_.insert(positions_.end(), xyz.begin(), xyz.end());
      orientations_.push_back(q);
    }
    per_frame_ = xyz.size();
    to_wire(info_, desc_env_.mutable_description());
  }
  std::optional<std::uint64_t> next_offset_ns() const override {
    if (!loop_ && n_ >= frames_) return std::nullopt;
    if (n_ / frames_ != pass_) return frame_offset(n_);  // a new pass: its description first
    return std::min<std::uint64_t>(frame_offset(n_), desc_k_ * 1000000000ull);
  }
  bool next(std::string& out, std::uint64_t now) override {
    if (n_ / frames_ != pass_) {
      // The clip starts again: as a new session (a restarted sender), so the node starts its
      // window again instead of taking the jump from the last frame to the first for movement.
      pass_ = n_ / frames_;
      desc_env_.mutable_description()->set_session(info_.session + std::uint32_t(pass_));
      desc_env_.SerializeToString(&out);
      return false;
    }
    if (desc_k_ * 1'000'000'000ull <= frame_offset(n_)) {
      ++desc_k_;
      desc_env_.SerializeToString(&out);
      return false;
    }
    const std::size_t f = n_ % frames_;
    auto* fr = env_.mutable_frame();
    fr->set_stream_id(id_);
    fr->set_session(info_.session + std::uint32_t(pass_));
    fr->set_sequence(n_);
    fr->set_capture_time_ns(now);
    fr->mutable_positions()->Clear();
    fr->mutable_positions()->Add(positions_.begin() + long(f * per_frame_),
                                 positions_.begin() + long((f + 1) * per_frame_));
    fr->mutable_root_orientation()->Clear();
    fr->mutable_root_orientation()->Add(orientations_[f].begin(), orientations_[f].end());
    env_.SerializeToString(&out);
    ++n_;
    return true;
  }
  std::string name() const override { return id_; }
  std::uint64_t frames_sent() const override { return n_; }
  std::uint64_t frames_total() const override { return frames_; }
  double duration_s() const override { return double(frames_) / rate_; }

 private:
  std::uint64_t frame_offset(std::uint64_t n) const {
    return static_cast<std::uint64_t>(std::llround(double(n) * 1e9 / rate_));
  }
  std::string id_;
  bool loop_;
  std::size_t frames_;
  double rate_;
  StreamInfo info_;
  std::vector<float> positions_;
  std::vector<std::array<float, 4>> orientations_;
  std::size_t per_frame_ = 0;
  wire::Envelope desc_env_, env_;
  std::uint64_t n_ = 0, desc_k_ = 0;
  std::uint64_t pass_ = 0;  // of the last message sent (its session: info_.session + pass_)
};

class RecordingTrack final : public Track {
 public:
  RecordingTrack(const std::string& path, RecordingIndex index, bool loop)
      : path_(path), index_(std::move(index)), reader_(path), loop_(loop) {
    const auto& rs = index_.records;
    if (!rs.empty()) {
      t0_ = rs.front().receive_time_ns;
      std::uint64_t t1 = t0_;
      for (const auto& r : rs) {
        t0_ = std::min(t0_, r.receive_time_ns);
        t1 = std::max(t1, r.receive_time_ns);
        if (r.frame) ++frames_;
      }
      // A recording spans hours, not years: a receive time a week from the others is damage,
      // and its offset would overflow the schedule (start + offset in int64 nanoseconds).
      constexpr std::uint64_t kMaxSpan = 7ull * 24 * 3600 * 1'000'000'000ull;
      if (t1 - t0_ > kMaxSpan) {
        for (std::size_t k = 0; k < rs.size(); ++k)
          if (rs[k].receive_time_ns - t0_ > kMaxSpan)
            throw std::runtime_error(
                path + ": record " + std::to_string(k + 1) + " was received " +
                std::to_string((rs[k].receive_time_ns - t0_) / 1'000'000'000ull) +
                " s after the first: more than a week apart, a damaged "
                "receive time");
      }
      // one pass lasts until the last record plus one mean record interval
      span_ = t1 - t0_ + (rs.size() > 1 ? (t1 - t0_) / (rs.size() - 1) : 1'000'000);
    }
  }
  std::optional<std::uint64_t> next_offset_ns() const override {
    if (index_.records.empty() || (!loop_ && pass_ > 0)) return std::nullopt;
    return pass_ * span_ + (index_.records[i_].receive_time_ns - t0_);
  }
  bool next(std::string& out, std::uint64_t) override {
    reader_.read(index_.records[i_], entry_);
    wire::Envelope& env = *entry_.mutable_envelope();
    const bool frame = env.has_frame();
    if (pass_ > 0) {  // a pass after the first: a restarted sender (see make_recording_track)
      if (env.has_frame())
        env.mutable_frame()->set_session(env.frame().session() + std::uint32_t(pass_));
      if (env.has_description())
        env.mutable_description()->set_session(env.description().session() + std::uint32_t(pass_));
    }
    env.SerializeToString(&out);
    if (frame) ++sent_;
    if (++i_ == index_.records.size()) {
      i_ = 0;
      ++pass_;
    }
    return frame;
  }
  std::string name() const override { return path_; }
  std::uint64_t frames_sent() const override { return sent_; }
  std::uint64_t frames_total() const override { return frames_; }
  double duration_s() const override { return double(span_) * 1e-9; }

 private:
  std::string path_;
  RecordingIndex index_;
  RecordReader reader_;
  bool loop_;
  std::uint64_t t0_ = 0, span_ = 0, frames_ = 0, sent_ = 0;
  std::size_t i_ = 0;
  std::uint64_t pass_ = 0;
  wire::RecordEntry entry_;  // reused
};

}  // namespace

std::unique_ptr<Track> make_clip_track(const mocap::LoadedClip& clip, const std::string& id,
                                       bool loop) {
  if (!valid_stream_id(id))
    throw std::invalid_argument("stream id '" + id + "' is invalid (use [A-Za-z0-9_.:-], 1..64)");
  return std::make_unique<ClipTrack>(clip, id, loop);
}

std::unique_ptr<Track> make_recording_track(const std::string& path, RecordingIndex index,
                                            bool loop) {
  return std::make_unique<RecordingTrack>(path, std::move(index), loop);
}

ReplayStats run_replay(std::vector<std::unique_ptr<Track>>& tracks, Sink& sink, double speed,
                       const std::atomic<bool>& stop, const std::function<void(double)>& status) {
  using clock = std::chrono::steady_clock;
  ::prctl(PR_SET_TIMERSLACK, 1UL);  // wake up on time, not up to 50 us late
  ReplayStats st;
  const auto start = clock::now();
  auto next_status = start + std::chrono::seconds(1);
  std::string buf;
  while (!stop.load(std::memory_order_relaxed)) {
    Track* best = nullptr;
    std::uint64_t best_t = 0;
    for (auto& t : tracks) {
      const auto o = t->next_offset_ns();
      if (o && (!best || *o < best_t)) {
        best = t.get();
        best_t = *o;
      }
    }
    if (!best) break;
    if (speed > 0) {
      // (offsets are at most a week per pass, speed > 0 tiny only by choice: clamp to ~100 years)
      const double ns = std::min(double(best_t) / speed, 3e18);
      const auto due = start + std::chrono::nanoseconds(static_cast<std::int64_t>(ns));
      // Long waits in 50 ms slices so a stop request is seen; the last one to the exact time.
      for (auto now = clock::now();
           due - now > std::chrono::milliseconds(50) && !stop.load(std::memory_order_relaxed);
           now = clock::now()) {
        std::this_thread::sleep_for(std::chrono::milliseconds(50));
      }
      std::this_thread::sleep_until(due);
      const double late_ms = std::chrono::duration<double, std::milli>(clock::now() - due).count();
      st.max_lateness_ms = std::max(st.max_lateness_ms, late_ms);
    }
    const bool frame = best->next(buf, now_ns());
    if (sink.send(buf)) {
      ++st.sent;
      if (frame) ++st.frames;
    } else {
      ++st.not_sent;
    }
    if (status && clock::now() >= next_status) {
      status(std::chrono::duration<double>(clock::now() - start).count());
      next_status += std::chrono::seconds(1);
    }
  }
  return st;
}

}  // namespace kinespec::stream
