// Live teaching's session folder (stream/teaching.hpp): what is kept of which stream, the
// ranges it writes, the mistakes it refuses, and that training reads back exactly the frames of
// each example.
#include "learn/teaching.hpp"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <sstream>

#include "node_helpers.hpp"
#include "stream/recording.hpp"
#include "learn/training.hpp"

namespace ks = kinespec::stream;
namespace kl = kinespec::learn;
namespace fs = std::filesystem;
namespace wire = kinespec::wire;
using namespace kinespec::test;

namespace {

struct TempDir {
  fs::path path;
  TempDir() {
    path = fs::temp_directory_path() /
           ("kinespec-teach-" + std::to_string(::getpid()) + "-" + std::to_string(ks::now_ns()));
  }
  ~TempDir() { fs::remove_all(path); }
};

std::string bytes_of(const wire::Envelope& e) {
  std::string s;
  e.SerializeToString(&s);
  return s;
}

std::vector<std::string> lines_of(const std::string& path) {
  std::ifstream in(path);
  std::vector<std::string> out;
  for (std::string l; std::getline(in, l);) out.push_back(l);
  return out;
}

}  // namespace

TEST(Teaching, KeepsDescriptionsOnceAndFramesOnlyOfOpenExamples) {
  TempDir dir;
  kl::TeachingSession t((dir.path / "room").string());
  const SentClip a = sent_clip(cmu("walk/35_02.bvh"), "ann", 1);
  const SentClip b = sent_clip(cmu("run/09_01.bvh"), "ben", 2);
  // no description yet: an example cannot start
  EXPECT_THROW(t.start("ann", "walk"), std::runtime_error);
  std::uint64_t ns = 1'000'000'000;
  const auto send_frames = [&](std::size_t from, std::size_t to) {
    for (std::size_t f = from; f < to; ++f, ns += 8'333'333) {
      t.offer(bytes_of(frame(a, f % a.positions.size(), f)), ns);
      t.offer(bytes_of(frame(b, f % b.positions.size(), f)), ns);
    }
    t.flush();
  };
  for (int k = 0; k < 3; ++k) {  // senders repeat their descriptions: kept once each
    t.offer(bytes_of(description(a.info)), ns);
    t.offer(bytes_of(description(b.info)), ns);
  }
  send_frames(0, 50);                                         // nothing open: not kept
  EXPECT_THROW(t.start("ann", "still"), std::runtime_error);  // the labeller's own names
  EXPECT_THROW(t.start("ann", "a/b"), std::runtime_error);
  EXPECT_THROW(t.start("ann", ""), std::runtime_error);
  t.start("ann", "walk");
  EXPECT_THROW(t.start("ann", "run"), std::runtime_error);  // one open example per stream
  send_frames(50, 290);
  const kl::Example e = t.stop("ann");
  EXPECT_EQ(e.frames, 240u);
  EXPECT_EQ(e.label, "walk");
  EXPECT_THROW(t.stop("ann"), std::runtime_error);  // none open now
  t.start("ben", "run");
  t.offer(bytes_of(description(b.info)), ns);  // a repeat, not kept
  send_frames(290, 530);
  EXPECT_EQ(t.stop("ben").frames, 240u);
  t.start("ann", "walk");
  EXPECT_THROW(t.stop("ann"), std::runtime_error);  // no frame meanwhile: nothing kept

  // the recording: 2 descriptions and the 480 frames of the examples, nothing else
  const ks::Recording rec = ks::read_recording(t.recording_path());
  ASSERT_TRUE(rec.damaged.empty());
  std::size_t descriptions = 0, frames = 0;
  for (const auto& r : rec.entries) (r.envelope().has_description() ? descriptions : frames) += 1;
  EXPECT_EQ(descriptions, 2u);
  EXPECT_EQ(frames, 480u);
  // the ranges beside it hold each example's frames exactly: training reads back 240 frames
  // each, the windows of a clip streamed from those frames
  fs::path ranges_path = t.recording_path();
  ranges_path.replace_extension(".ranges.tsv");
  const auto ranges = kl::read_ranges(ranges_path.string());
  ASSERT_EQ(ranges.size(), 2u);
  EXPECT_EQ(ranges[0].stream, "ann");
  EXPECT_EQ(ranges[1].label, "run");
  const kl::PipelineSettings settings;
  kl::AnalyzerCache analyzers(settings.weights);
  const auto clips = kl::stream_recorded_ranges(t.recording_path(), ranges, settings, analyzers);
  ASSERT_EQ(clips.size(), 2u);
  for (const auto& c : clips) {
    ASSERT_FALSE(c.windows.empty());
    // the newest frame of the last window is the example's last (sequence 289 or 529)
    EXPECT_EQ(c.windows.back().frame, c.category == "walk" ? 289u : 529u) << c.name;
  }

  // undo forgets the last example: its line leaves the file
  EXPECT_EQ(t.undo().label, "run");
  const auto lines = lines_of(ranges_path.string());
  ASSERT_EQ(lines.size(), 2u);  // header + ann's
  EXPECT_EQ(lines[0], "stream\tstart\tend\tlabel");
  EXPECT_EQ(lines[1].substr(0, 4), "ann\t");
  EXPECT_EQ(t.undo().label, "walk");
  EXPECT_THROW(t.undo(), std::runtime_error);

  // the state names the session and every label kept in the folder
  t.start("ben", "run");
  const std::string state = t.state_json(ns);
  EXPECT_NE(state.find("\"open\":[{\"frames\":0,\"label\":\"run\""), std::string::npos) << state;
  EXPECT_NE(state.find(t.recording_path()), std::string::npos);
}

TEST(Teaching, TrainsFromEveryRecordingInTheFolderAndNeedsTwoMovements) {
  TempDir dir;
  const std::string room = (dir.path / "room").string();
  const auto opts = kl::few_shot_options(kl::PipelineSettings{});
  // one example a session, each in a session of its own (its own files in the folder)
  const auto teach_one = [&](const std::string& path, const std::string& id, std::uint32_t session,
                             const std::string& label) {
    kl::TeachingSession t(room);
    const SentClip c = sent_clip(cmu(path), id, session);
    t.offer(bytes_of(description(c.info)), 1);
    t.start(id, label);
    for (std::size_t f = 0; f < 400; ++f)
      t.offer(bytes_of(frame(c, f % c.positions.size(), f)), 2 + f * 8333333);
    t.flush();
    (void)t.stop(id);
  };
  teach_one("walk/35_02.bvh", "ann", 1, "walk");
  EXPECT_THROW((void)kl::train_from_folder(room, opts), std::runtime_error);  // one movement
  teach_one("run/09_01.bvh", "ben", 2, "run");
  std::size_t recordings = 0;
  for (const auto& e : fs::directory_iterator(room)) recordings += e.path().extension() == ".kspec";
  EXPECT_EQ(recordings, 2u);
  const kl::TaughtModel m = kl::train_from_folder(room, opts);
  EXPECT_EQ(m.examples, 2u);
  EXPECT_EQ(fs::path(m.path).filename(), "taught-1.json");
  EXPECT_EQ(m.model.id.substr(0, 8), "taught-1");
  EXPECT_EQ(m.model.classifier.names, (std::vector<std::string>{"walk", "run"}));
  EXPECT_EQ(fs::path(kl::train_from_folder(room, opts).path).filename(), "taught-2.json");
}

// A range over a sender's restart (or a looping replay's next pass) streams each session as the
// node did: from its own description, the window started again; it used to keep only the last
// session's frames.
TEST(Teaching, ARangeOverASendersRestartStreamsEachSession) {
  TempDir dir;
  fs::create_directories(dir.path);
  const std::string path = (dir.path / "r.kspec").string();
  const SentClip a = sent_clip(cmu("walk/35_02.bvh"), "ann", 1);
  const SentClip b = sent_clip(cmu("walk/35_02.bvh"), "ann", 2);
  {
    ks::RecordingWriter w(path);
    std::uint64_t ns = 1'000'000'000;
    w.add(ns, bytes_of(description(a.info)));
    for (std::size_t f = 0; f < 300; ++f, ns += 8'333'333)
      w.add(ns, bytes_of(frame(a, f % a.positions.size(), f)));
    w.add(ns, bytes_of(description(b.info)));
    for (std::size_t f = 300; f < 600; ++f, ns += 8'333'333)
      w.add(ns, bytes_of(frame(b, (f - 300) % b.positions.size(), f)));
    w.flush();
  }
  const kl::PipelineSettings settings;
  kl::AnalyzerCache analyzers(settings.weights);
  const auto windows = [&](double from, double to) {
    return kl::stream_recorded_ranges(path, {{"ann", "walk", from, to, 1}}, settings, analyzers)[0]
        .windows;
  };
  const auto whole = windows(0, 10), first = windows(0, 2.495), second = windows(2.495, 10);
  ASSERT_FALSE(first.empty());
  ASSERT_FALSE(second.empty());
  ASSERT_EQ(whole.size(), first.size() + second.size());
  EXPECT_EQ(whole[first.size() - 1].frame, 299u);
  // the second session's first window as long after its first frame (300) as the first's
  EXPECT_EQ(whole[first.size()].frame, second.front().frame);
  EXPECT_EQ(second.front().frame - 300, first.front().frame);
  for (std::size_t i = 0; i < second.size(); ++i)
    ASSERT_EQ(whole[first.size() + i].embedding, second[i].embedding) << i;
}
