// tools/pid_cache.cpp: the kinespec program's getpid() without a system call (libzmq asks on every
// command it passes between threads). It must still be the calling process's pid, in a fork's
// child too (libzmq's fork check relies on it).
#include <gtest/gtest.h>
#include <sys/syscall.h>
#include <sys/wait.h>
#include <unistd.h>

TEST(PidCache, IsThePidAndFollowsAFork) {
  const pid_t mine = ::getpid();
  EXPECT_EQ(mine, pid_t(::syscall(SYS_getpid)));
  const pid_t child = ::fork();
  ASSERT_GE(child, 0);
  if (child == 0) ::_exit(::getpid() == pid_t(::syscall(SYS_getpid)) && ::getpid() != mine ? 0 : 1);
  int status = 0;
  ASSERT_EQ(::waitpid(child, &status, 0), child);
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 0) << "the child's getpid() was not its own pid";
  EXPECT_EQ(::getpid(), mine);
}
