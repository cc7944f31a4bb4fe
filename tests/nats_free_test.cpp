// tools/nats_free.cpp: a NATS message is freed by the thread that destroys it. libnats must call
// the executable's natsGC_collect() (through its PLT), or its collector thread is woken for every
// message again; the sanitizer pass's leak check sees a message that nobody freed.
#include <gtest/gtest.h>
#include <nats/nats.h>

#include <cstdint>

namespace kinespec::tools {
std::uint64_t nats_frees_declined() noexcept;
}

TEST(NatsFree, MessagesAreFreedByTheThreadThatDestroysThem) {
  ASSERT_EQ(nats_Open(-1), NATS_OK);  // (its collector thread started, as in the node)
  for (int i = 0; i < 3; ++i) {
    natsMsg* m = nullptr;
    ASSERT_EQ(natsMsg_Create(&m, "kinespec.frames.a", nullptr, "frame", 5), NATS_OK);
    EXPECT_STREQ(natsMsg_GetData(m), "frame");
    const std::uint64_t before = kinespec::tools::nats_frees_declined();
    natsMsg_Destroy(m);
    EXPECT_EQ(kinespec::tools::nats_frees_declined(), before + 1)
        << "libnats did not ask this program's natsGC_collect()";
  }
}
