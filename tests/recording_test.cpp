// .kspec recordings: CRC-32C against published check values, the version-2 reader's
// resynchronisation after damage (every byte accounted for), and version 1 still read.
#include "stream/recording.hpp"

#include <gtest/gtest.h>

#include <fstream>
#include <random>
#include <string>

#include "stream/crc32c.hpp"
#include "stream/wire.hpp"

namespace ks = kinespec::stream;
namespace wire = kinespec::wire;

namespace {

std::string slurp(const std::string& path) {
  FILE* f = std::fopen(path.c_str(), "rb");
  std::string s;
  char buf[65536];
  for (std::size_t n; (n = std::fread(buf, 1, sizeof buf, f)) > 0;) s.append(buf, n);
  std::fclose(f);
  return s;
}

std::string envelope(int k) {
  wire::Envelope e;
  auto* f = e.mutable_frame();
  static const char* const kIds[] = {"s0", "s1", "s2"};
  f->set_stream_id(kIds[k % 3]);
  f->set_sequence(std::uint64_t(k));
  for (int j = 0; j < 3 * (1 + k % 20); ++j) f->add_positions(0.25 * j + k);
  return e.SerializeAsString();
}

/// A version-2 recording of n records, and the byte offset where each record starts.
std::string recording(int n, std::vector<std::size_t>& starts) {
  const std::string path = ::testing::TempDir() + "rec_test.kspec";
  {
    ks::RecordingWriter w(path);
    for (int k = 0; k < n; ++k) {
      starts.push_back(w.bytes());
      w.add(1'000'000'000ull + std::uint64_t(k) * 8'333'333ull, envelope(k));
    }
    w.flush();
  }
  starts.push_back(slurp(path).size());
  return slurp(path);
}

std::vector<std::uint64_t> sequences(const ks::Recording& r) {
  std::vector<std::uint64_t> out;
  for (const auto& e : r.entries) out.push_back(e.envelope().frame().sequence());
  return out;
}

}  // namespace

// RFC 3720 appendix B.4 and the common "123456789" check value.
TEST(Crc32c, PublishedCheckValues) {
  EXPECT_EQ(ks::crc32c("123456789"), 0xE3069283u);
  EXPECT_EQ(ks::crc32c(std::string(32, '\0')), 0x8A9136AAu);
  EXPECT_EQ(ks::crc32c(std::string(32, '\xff')), 0x62A8AB43u);
  std::string inc, dec;
  for (int i = 0; i < 32; ++i) inc.push_back(char(i)), dec.push_back(char(31 - i));
  EXPECT_EQ(ks::crc32c(inc), 0x46DD794Eu);
  EXPECT_EQ(ks::crc32c(dec), 0x113FDB5Cu);
  EXPECT_EQ(ks::crc32c_portable("123456789"), 0xE3069283u);
}

TEST(Crc32c, HardwareEqualsTableAndChains) {
  std::mt19937 rng(7);
  for (int n = 0; n < 300; ++n) {
    std::string s(std::size_t(n), '\0');
    for (auto& c : s) c = char(rng());
    ASSERT_EQ(ks::crc32c(s), ks::crc32c_portable(s)) << n;
    const std::size_t cut = std::size_t(n) / 3;
    ASSERT_EQ(
        ks::crc32c(std::string_view(s).substr(cut), ks::crc32c(std::string_view(s).substr(0, cut))),
        ks::crc32c(s));
  }
}

TEST(Recording, IntactFileReadsEveryRecord) {
  std::vector<std::size_t> starts;
  const std::string d = recording(200, starts);
  EXPECT_EQ(d.substr(0, 8), "KSPECRC2");
  const auto r = ks::parse_recording(d, "t.kspec");
  EXPECT_EQ(r.version, 2);
  EXPECT_TRUE(r.damaged.empty());
  ASSERT_EQ(r.entries.size(), 200u);
  for (int k = 0; k < 200; ++k) {
    EXPECT_EQ(r.entries[k].envelope().SerializeAsString(), envelope(k));
    EXPECT_EQ(r.entries[k].receive_time_ns(), 1'000'000'000ull + std::uint64_t(k) * 8'333'333ull);
  }
  EXPECT_TRUE(r.problems("t.kspec").empty());
}

// A bit flip inside record 10, a destroyed header of record 50, 1000 junk bytes (with a fake
// marker in them) before record 120 and a torn last record: exactly those are lost, each
// reported with its byte range, and every other record is read.
TEST(Recording, DamageIsSkippedAndReportedByRange) {
  std::vector<std::size_t> s;
  std::string d = recording(200, s);
  d[s[10] + 20] ^= 0x10;  // inside record 10's payload
  d[s[50]] = 'x';         // record 50's marker
  d[s[50] + 5] = '\x7f';  // and its length
  std::string junk(1000, '\x5a');
  junk.replace(300, 4, std::string(ks::kRecordMarker, 4));  // a marker that starts no record
  d.insert(s[120], junk);
  d.resize(d.size() - 5);  // record 199 torn
  const auto shift = [&](int k) { return s[std::size_t(k)] + (k >= 120 ? 1000 : 0); };

  const auto r = ks::parse_recording(d, "d.kspec");
  std::vector<std::uint64_t> want;
  for (std::uint64_t k = 0; k < 199; ++k)
    if (k != 10 && k != 50) want.push_back(k);
  EXPECT_EQ(sequences(r), want);
  ASSERT_EQ(r.damaged.size(), 4u);
  EXPECT_EQ(r.damaged[0].begin, shift(10));
  EXPECT_EQ(r.damaged[0].end, shift(11));
  EXPECT_EQ(r.damaged[0].what, "checksum mismatch");
  EXPECT_EQ(r.damaged[1].begin, shift(50));
  EXPECT_EQ(r.damaged[1].end, shift(51));
  EXPECT_EQ(r.damaged[2].begin, s[120]);
  EXPECT_EQ(r.damaged[2].end, shift(120));
  EXPECT_EQ(r.damaged[3].begin, shift(199));
  EXPECT_EQ(r.damaged[3].end, d.size());
  EXPECT_NE(r.damaged[3].what.find("torn record"), std::string::npos) << r.damaged[3].what;
  EXPECT_EQ(r.damaged[1].records_before, 49u);
  const auto p = r.problems("d.kspec");
  ASSERT_EQ(p.size(), 5u);
  EXPECT_NE(
      p[0].find("d.kspec: bytes " + std::to_string(shift(10)) + ".." + std::to_string(shift(11))),
      std::string::npos)
      << p[0];
  EXPECT_NE(p[4].find("4 damaged range(s)"), std::string::npos) << p[4];
  EXPECT_NE(p[4].find("197 whole records"), std::string::npos) << p[4];
}

// What replay reads (an index of the file, then each record from the file as it is sent) is
// what the whole file in memory holds: the same records, the same damaged ranges and reports.
TEST(Recording, TheIndexReadsWhatTheWholeFileHolds) {
  std::vector<std::size_t> s;
  std::string d = recording(300, s);
  d[s[10] + 20] ^= 0x10;
  d.insert(s[120], std::string(700, '\x5a'));
  d.resize(d.size() - 5);
  const std::string path = ::testing::TempDir() + "index.kspec";
  { std::ofstream(path, std::ios::binary) << d; }
  const auto whole = ks::parse_recording(d, path);
  const auto index = ks::index_recording(path);
  EXPECT_EQ(index.version, 2);
  EXPECT_EQ(index.problems(path), whole.problems(path));
  EXPECT_EQ(index.record_bytes, whole.record_bytes);
  ASSERT_EQ(index.records.size(), whole.entries.size());
  ks::RecordReader reader(path);
  wire::RecordEntry e;
  for (std::size_t k = 0; k < index.records.size(); ++k) {
    reader.read(index.records[k], e);
    ASSERT_EQ(e.SerializeAsString(), whole.entries[k].SerializeAsString()) << k;
    EXPECT_EQ(index.records[k].receive_time_ns, e.receive_time_ns());
    EXPECT_EQ(index.records[k].frame, e.envelope().has_frame());
  }
  // the file changed under the reader: a clear error naming it and the byte
  std::ofstream(path, std::ios::binary) << d.substr(0, 100);
  try {
    reader.read(index.records.back(), e);
    ADD_FAILURE() << "no error";
  } catch (const std::runtime_error& err) {
    EXPECT_NE(std::string(err.what()).find(path + ": byte "), std::string::npos) << err.what();
  }
}

// Version 1 (a varint length per record, no checksum) is still read; damage ends the file there.
TEST(Recording, VersionOneStillReads) {
  std::string d = "KSPECRC1";
  for (int k = 0; k < 50; ++k) {
    wire::RecordEntry e;
    e.set_receive_time_ns(std::uint64_t(k) + 1);
    *e.mutable_envelope() = [&] {
      wire::Envelope v;
      v.ParseFromString(envelope(k));
      return v;
    }();
    const std::string b = e.SerializeAsString();
    ks::append_varint(d, b.size());
    d += b;
  }
  auto r = ks::parse_recording(d, "old.kspec");
  EXPECT_EQ(r.version, 1);
  EXPECT_TRUE(r.damaged.empty());
  ASSERT_EQ(r.entries.size(), 50u);
  EXPECT_EQ(r.entries[49].envelope().SerializeAsString(), envelope(49));
  d.resize(d.size() - 3);
  r = ks::parse_recording(d, "old.kspec");
  EXPECT_EQ(r.entries.size(), 49u);
  ASSERT_EQ(r.damaged.size(), 1u);
  EXPECT_EQ(r.damaged[0].end, d.size());
}

TEST(Recording, UnknownHeadersAreClearErrors) {
  for (const auto& [bytes, msg] : std::vector<std::pair<std::string, std::string>>{
           {"KSPECRC9rest", "kinespec recording of unknown version '9'"},
           {"hello world", "not a kinespec recording"},
           {"", "not a kinespec recording"}}) {
    try {
      (void)ks::parse_recording(bytes, "x.kspec");
      ADD_FAILURE() << bytes;
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find("x.kspec: " + msg), std::string::npos) << e.what();
    }
  }
}
