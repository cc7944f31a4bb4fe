// Every NATS message freed by the thread that destroys it, not by libnats's collector thread.
// natsMsg_Destroy() hands a message to natsGC_collect(), which queues it for a thread of the
// library and wakes that thread whenever it sleeps: at light load once for nearly every message,
// and on a paravirtualised kernel the wake-up preempts the node's thread, which then wakes the
// collector again from the lock it holds. That was a fifth of a NATS node's CPU at 50 performers
// (bench/README, "NATS: the collector thread"). The function's contract in libnats (gc.h:
// "Returns 'true' if the GC takes ownership, 'false' otherwise (in this case, the caller is
// responsible for freeing the object)") lets it decline, and natsMsg_Destroy() then frees the
// message at once, in the caller's thread. The executable's definition comes first in symbol
// lookup and libnats calls the function through its PLT, so this one is the library's; the test
// NatsFree.MessagesAreFreedByTheThreadThatDestroysThem checks that it is called.
#include <atomic>
#include <cstdint>

namespace {
std::atomic<std::uint64_t> declined{0};
}

extern "C" bool natsGC_collect(void* /*item*/) noexcept {
  declined.fetch_add(1, std::memory_order_relaxed);
  return false;
}

namespace kinespec::tools {
/// How many objects libnats offered its collector thread and the caller freed instead.
std::uint64_t nats_frees_declined() noexcept { return declined.load(std::memory_order_relaxed); }
}  // namespace kinespec::tools
