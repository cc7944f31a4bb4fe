// stream/settings.hpp, the pipeline settings' one home: every form is written from the one list
// of fields (for_each_field). Before, the fields were spelt out about nine times, the model's
// check skipped hop_frames and min_fill, and min_fill lived in two places (the node's and the
// model's, the labeller taking the larger).
#include "stream/settings.hpp"

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>
#include <set>

namespace ks = kinespec::stream;

namespace {
ks::PipelineSettings odd() {  // a value in every field that is not its default
  ks::PipelineSettings s;
  s.filter = kinespec::dsp::FilterKind::chebyshev1;
  s.order = 3;
  s.cutoff_hz = 4.5;
  s.ripple_db = 0.25;
  s.window_s = 1.5;
  s.hop_frames = 4;
  s.weights = {0.5, 2};
  s.max_bridge_s = 0.2;
  s.min_fill = 0.75;
  return s;
}
}  // namespace

TEST(Settings, EveryFieldIsListedOnceAndRoundTripsThroughJson) {
  ks::PipelineSettings s = odd();
  std::set<std::string> names;
  int n = 0;
  ks::for_each_field(s, [&](const char* name, auto&, bool) {
    names.insert(name);
    ++n;
  });
  EXPECT_EQ(n, 10);
  EXPECT_EQ(names.size(), 10u);
  const nlohmann::json j = s;
  EXPECT_EQ(j.size(), 10u);
  EXPECT_EQ(j["filter"], "chebyshev1");
  EXPECT_EQ(ks::settings_from_json(j), s);
  EXPECT_NE(ks::settings_from_json(j), ks::PipelineSettings{});
  nlohmann::json old = j;  // a file before max_bridge_s was written: the default
  old.erase("max_bridge_s");
  EXPECT_DOUBLE_EQ(ks::settings_from_json(old).max_bridge_s, 0.1);
  nlohmann::json missing = j;
  missing.erase("order");
  EXPECT_THROW((void)ks::settings_from_json(missing), std::invalid_argument);
  nlohmann::json wrong = j;
  wrong["hop_frames"] = -1;
  EXPECT_THROW((void)ks::settings_from_json(wrong), std::invalid_argument);
  wrong = j;
  wrong["window_s"] = "two";
  EXPECT_THROW((void)ks::settings_from_json(wrong), std::invalid_argument);
  wrong = j;
  wrong["min_fill"] = 2;  // out of range: validate()
  EXPECT_THROW((void)ks::settings_from_json(wrong), std::invalid_argument);
}

TEST(Settings, AModelIsToldEveryBoundFieldThatDiffers) {
  const ks::PipelineSettings mine = odd();
  EXPECT_EQ(ks::differences(mine, mine), "");
  ks::PipelineSettings theirs = mine;
  theirs.hop_frames = 1;        // the node's own: how often updates come
  theirs.max_bridge_s = 0.05;   // the node's own: what a gap is
  EXPECT_EQ(ks::differences(mine, theirs), "");
  theirs.min_fill = 0.5;
  theirs.window_s = 2;
  EXPECT_EQ(ks::differences(mine, theirs),
            "window_s is 1.5 here but 2 in the model; min_fill is 0.75 here but 0.5 in the model");
  ks::PipelineSettings butter = theirs;  // a ripple binds only a Chebyshev I filter
  butter.filter = kinespec::dsp::FilterKind::butterworth;
  ks::PipelineSettings butter2 = butter;
  butter2.ripple_db = 3;
  EXPECT_EQ(ks::differences(butter, butter2), "");
}

TEST(Settings, TheWireFormHoldsEveryField) {
  const auto m = ks::to_wire(odd());
  EXPECT_EQ(m.filter(), "chebyshev1");
  EXPECT_EQ(m.order(), 3);
  EXPECT_DOUBLE_EQ(m.cutoff_hz(), 4.5);
  EXPECT_DOUBLE_EQ(m.ripple_db(), 0.25);
  EXPECT_DOUBLE_EQ(m.window_s(), 1.5);
  EXPECT_EQ(m.hop_frames(), 4u);
  EXPECT_DOUBLE_EQ(m.k1(), 0.5);
  EXPECT_DOUBLE_EQ(m.k2(), 2);
  EXPECT_DOUBLE_EQ(m.max_bridge_s(), 0.2);
  EXPECT_DOUBLE_EQ(m.min_fill(), 0.75);
}
