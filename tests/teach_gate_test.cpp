// room::TeachGate, who may teach through the dashboard's page, without sockets: a page offers
// the token when its WebSocket opens; no token watches, a wrong one is refused, the right one
// from beyond loopback is refused unless remote teaching was asked for. The process-level test
// (security_test.py DashboardDoor) checks the door end to end on loopback; the peers beyond
// loopback are here, where no test needs to bind a network address.
#include "room/teach_gate.hpp"

#include <gtest/gtest.h>
#include <sys/stat.h>

#include <fstream>
#include <set>

namespace kr = kinespec::room;
using V = kr::TeachGate::Verdict;
using boost::asio::ip::make_address;

TEST(TeachGate, OnlyTheRightTokenFromHereTeaches) {
  const std::string token = kr::TeachGate::make_token();
  ASSERT_EQ(token.size(), kr::TeachGate::kTokenChars);
  const kr::TeachGate gate(token, false);
  const auto here = make_address("127.0.0.1"), there = make_address("192.168.1.20");
  EXPECT_EQ(gate.judge("", here), V::read_only);
  EXPECT_EQ(gate.judge("", there), V::read_only);
  EXPECT_EQ(gate.judge(token, here), V::teacher);
  EXPECT_EQ(gate.judge(token, make_address("127.3.4.5")), V::teacher);
  EXPECT_EQ(gate.judge(token, make_address("::1")), V::teacher);
  EXPECT_EQ(gate.judge(token, make_address("::ffff:127.0.0.1")), V::teacher);
  EXPECT_EQ(gate.judge(token, there), V::not_from_here);
  EXPECT_EQ(gate.judge(token, make_address("::ffff:10.0.0.1")), V::not_from_here);
  EXPECT_EQ(gate.judge(token, make_address("fe80::1")), V::not_from_here);
  std::string wrong = token;
  wrong[5] = wrong[5] == 'a' ? 'b' : 'a';
  EXPECT_EQ(gate.judge(wrong, here), V::wrong_token);
  EXPECT_EQ(gate.judge(token.substr(1), here), V::wrong_token);
  EXPECT_EQ(gate.judge(token + "0", here), V::wrong_token);
  const kr::TeachGate remote(token, true);
  EXPECT_EQ(remote.judge(token, there), V::teacher);
  EXPECT_EQ(remote.judge(wrong, there), V::wrong_token);
  const kr::TeachGate none;  // no --control: nobody teaches, a token changes nothing
  EXPECT_EQ(none.judge(token, here), V::read_only);
  EXPECT_THROW(kr::TeachGate("short", false), std::invalid_argument);
}

TEST(TeachGate, TokensAreNewEachTimeAndReadFromPrivateFilesOnly) {
  std::set<std::string> seen;
  for (int i = 0; i < 100; ++i) seen.insert(kr::TeachGate::make_token());
  EXPECT_EQ(seen.size(), 100u);
  const std::string path = ::testing::TempDir() + "teach.token";
  const std::string token = *seen.begin();
  std::ofstream(path) << token << "\n";
  ::chmod(path.c_str(), 0644);
  EXPECT_THROW((void)kr::TeachGate::load_token(path), std::runtime_error);  // others may read it
  ::chmod(path.c_str(), 0600);
  EXPECT_EQ(kr::TeachGate::load_token(path), token);
  std::ofstream(path) << "not a token\n";
  try {
    (void)kr::TeachGate::load_token(path);
    ADD_FAILURE() << "no token was taken";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("is no teaching token"), std::string::npos) << e.what();
  }
}

TEST(TeachGate, TheTokenIsReadFromTheQuery) {
  EXPECT_EQ(kr::TeachGate::offered("/ws"), "");
  EXPECT_EQ(kr::TeachGate::offered("/ws?teach=abc"), "abc");
  EXPECT_EQ(kr::TeachGate::offered("/ws?x=1&teach=abc&y=2"), "abc");
  EXPECT_EQ(kr::TeachGate::offered("/ws?xteach=abc"), "");
  EXPECT_EQ(kr::TeachGate::offered("/ws?teach="), "");
}
