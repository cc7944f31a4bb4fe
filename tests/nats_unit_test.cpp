// The NATS subjects' pieces that need no server (the rest: tests/nats_test.py, real servers).
#include <gtest/gtest.h>

#include "stream/nats.hpp"
#include "stream/wire.hpp"

namespace ks = kinespec::stream;
namespace nats = kinespec::stream::nats;

TEST(NatsSubjects, AStreamIdsTokenHasNoDotAndReadsBack) {
  for (const std::string id : {"dancer_a", "room1.eve", "a.b.c", "x:1-2", ".", "a..b"}) {
    ASSERT_TRUE(ks::valid_stream_id(id)) << id;
    const std::string t = nats::subject_token(id);
    EXPECT_EQ(t.find('.'), std::string::npos) << t;
    EXPECT_EQ(nats::stream_of_token(t), id);
  }
  EXPECT_EQ(nats::subject_token("room1.eve"), "room1%2Eeve");
}

TEST(NatsSubjects, ThePartitionOfASubject) {
  EXPECT_EQ(nats::partition_of_subject("kinespec.p.0.dancer_a"), 0);
  EXPECT_EQ(nats::partition_of_subject("kinespec.p.15.room1%2Eeve"), 15);
  EXPECT_EQ(nats::partition_of_subject("kinespec.p.123456.x"), 123456);
  for (const char* bad : {"kinespec.p.", "kinespec.p.x.a", "kinespec.p.3", "kinespec.p..a",
                          "kinespec.f.3.a", "kinespec.p.1234567.a", ""})
    EXPECT_EQ(nats::partition_of_subject(bad), -1) << bad;
}

TEST(NatsSubjects, NoServerIsAClearError) {
  try {
    nats::Connection c("nats://127.0.0.1:1", "test");
    FAIL() << "connected to port 1";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("nats://127.0.0.1:1"), std::string::npos) << e.what();
  }
}
