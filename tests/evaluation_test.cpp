// kinespec evaluate's figures as functions (stream/evaluation.hpp), worked by hand: recall per
// category over labelled windows, balanced accuracy as their mean, clip majority, changes per
// labelled minute, the confusion matrix's columns; and the folds of leave-one-take-out and
// leave-one-subject-out.
#include "learn/evaluation.hpp"

#include <gtest/gtest.h>

namespace ks = kinespec::stream;
namespace kl = kinespec::learn;

namespace {
kl::ClipResult clip(const std::string& category, std::vector<std::string> label,
                    std::vector<std::string> raw, double seconds, std::size_t changes) {
  kl::ClipResult r;
  r.name = category + "/x";
  r.category = category;
  r.label = std::move(label);
  r.raw = std::move(raw);
  r.labelled_s = seconds;
  r.changes = changes;
  return r;
}
}  // namespace

TEST(Evaluation, ScoresWorkedByHand) {
  const std::vector<kl::ClipResult> results = {
      // walk: 3 of 4 windows right (raw 2), majority walk
      clip("walk", {"walk", "walk", "run", "walk"}, {"walk", "run", "run", "walk"}, 30, 2),
      // run: 1 of 3 right, majority unknown; a second run clip without a labelled window
      clip("run", {"unknown", "unknown", "run"}, {"run", "unknown", "run"}, 30, 1),
      clip("run", {}, {}, 0, 0),
  };
  const kl::Scores s = kl::score(results);
  EXPECT_EQ(s.categories, (std::vector<std::string>{"run", "walk"}));
  EXPECT_EQ(s.columns, (std::vector<std::string>{"run", "walk", "unknown"}));
  EXPECT_DOUBLE_EQ(s.recall(1), 0.75);
  EXPECT_DOUBLE_EQ(s.recall(0), 1.0 / 3);
  EXPECT_DOUBLE_EQ(s.balanced, (0.75 + 1.0 / 3) / 2);
  EXPECT_DOUBLE_EQ(s.balanced_raw, (0.5 + 2.0 / 3) / 2);
  EXPECT_DOUBLE_EQ(s.clip_majority, 0.5);  // of the 2 clips with a window: walk's
  EXPECT_EQ(s.clips, (std::vector<std::size_t>{1, 1}));
  EXPECT_DOUBLE_EQ(s.changes_per_minute, 3.0);  // 3 changes in 1 labelled minute
  // rows run, walk; columns run, walk, unknown
  EXPECT_EQ(s.confusion, (std::vector<std::vector<std::size_t>>{{1, 0, 2}, {1, 3, 0}}));
}

TEST(Evaluation, FoldsHoldOutTakesAndSubjects) {
  std::vector<kl::LabelledWindows> clips(5);
  const char* spec[5][3] = {{"walk", "35_01", "35"},
                            {"walk", "35_01", "35"},  // a take's copies
                            {"walk", "07_01", "07"},
                            {"run", "09_01", "09"},
                            {"run", "09_02", "09"}};
  for (int i = 0; i < 5; ++i) {
    clips[std::size_t(i)].category = spec[i][0];
    clips[std::size_t(i)].take = spec[i][1];
    clips[std::size_t(i)].subject = spec[i][2];
  }
  const auto takes = kl::make_folds(clips, kl::HoldOut::take);
  ASSERT_EQ(takes.size(), 4u);  // 07_01, 09_01, 09_02, 35_01 (key order)
  EXPECT_EQ(takes[3].test, (std::vector<std::size_t>{0, 1}));  // both copies out together
  EXPECT_EQ(takes[3].train, (std::vector<std::size_t>{2, 3, 4}));
  // subjects: only walk has two; run's single subject is not held out
  const auto subjects = kl::make_folds(clips, kl::HoldOut::subject);
  ASSERT_EQ(subjects.size(), 2u);
  EXPECT_EQ(subjects[0].test, (std::vector<std::size_t>{2}));     // subject 07
  EXPECT_EQ(subjects[1].test, (std::vector<std::size_t>{0, 1}));  // subject 35
  EXPECT_EQ(subjects[1].train, (std::vector<std::size_t>{2, 3, 4}));
  clips.resize(3);
  clips[2].subject = "35";
  EXPECT_THROW((void)kl::make_folds(clips, kl::HoldOut::subject), std::runtime_error);
  EXPECT_EQ(kl::make_folds(clips, kl::HoldOut::nothing)[0].test.size(), 3u);
}
