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
  EXPECT_EQ(nats::partition_of_subject("kinespec.p.0.UABC.dancer_a"), 0);
  EXPECT_EQ(nats::partition_of_subject("kinespec.p.15.anon-1f2e.room1%2Eeve"), 15);
  EXPECT_EQ(nats::partition_of_subject("kinespec.p.123456.s.x"), 123456);
  for (const char* bad : {"kinespec.p.", "kinespec.p.x.s.a", "kinespec.p.3", "kinespec.p..s.a",
                          "kinespec.f.3.s.a", "kinespec.p.1234567.s.a", "kinespec.p.0.dancer_a",
                          "kinespec.p.0..a", "kinespec.p.0.s.", "kinespec.p.0.s.a.b", ""})
    EXPECT_EQ(nats::partition_of_subject(bad), -1) << bad;
  // the servers' partition(16, 2): FNV-1a of the stream's token (values from the test's own
  // Python copy in nats_test.py, which the servers' mapping agrees with there)
  EXPECT_EQ(nats::partition_of_token("", 16), 0x811C9DC5u % 16);
  EXPECT_EQ(nats::partition_of_token("a", 16), 0xE40C292Cu % 16);
  EXPECT_EQ(nats::partition_of_token("foobar", 1000), 0xBF9CF968u % 1000);
}

TEST(NatsSubjects, URLsAreShownWithoutTheirCredentials) {
  EXPECT_EQ(nats::redacted("nats://127.0.0.1:4222"), "nats://127.0.0.1:4222");
  EXPECT_EQ(nats::redacted("nats://anna:s3cret@h:4222"), "nats://***@h:4222");
  EXPECT_EQ(nats::redacted("tls://tok@h:1,nats://u:p@g:2,nats://k:3"),
            "tls://***@h:1,nats://***@g:2,nats://k:3");
  EXPECT_EQ(nats::redacted("u:p@h:4222"), "***@h:4222");
}

TEST(NKeys, ASeedReadsBackToItsKeyAndSigns) {
  const auto k = nats::UserNKey::generate();
  const std::string seed = k.seed_text();
  EXPECT_EQ(seed.size(), 58u);
  EXPECT_EQ(seed.substr(0, 2), "SU");
  EXPECT_EQ(k.public_key().size(), 56u);
  EXPECT_EQ(k.public_key()[0], 'U');
  EXPECT_TRUE(nats::is_user_public_key(k.public_key()));
  const auto again = nats::UserNKey::from_text("# a comment\n" + seed + "\n", "test");
  EXPECT_EQ(again.public_key(), k.public_key());
  EXPECT_EQ(again.sign("nonce"), k.sign("nonce"));
  std::string damaged = seed;
  damaged[20] = damaged[20] == 'A' ? 'B' : 'A';
  EXPECT_THROW((void)nats::UserNKey::from_text(damaged, "test"), std::runtime_error);
  std::string key = k.public_key();
  key[10] = key[10] == 'A' ? 'B' : 'A';
  EXPECT_FALSE(nats::is_user_public_key(key));
  EXPECT_THROW((void)nats::UserNKey::from_text("no seed here", "test"), std::runtime_error);
}

TEST(NatsSubjects, NoServerIsAClearError) {
  try {
    nats::Connection c("nats://127.0.0.1:1", "test");
    FAIL() << "connected to port 1";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("nats://127.0.0.1:1"), std::string::npos) << e.what();
  }
}
