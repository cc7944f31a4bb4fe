// libFuzzer target: the .kspec reader (both versions) on arbitrary bytes. Bad headers throw
// std::runtime_error; after a good header nothing throws and every byte is accounted for: the
// damaged ranges are in order, do not overlap, lie inside the file, and with the whole records
// they cover the file exactly.
#include <cstdint>
#include <stdexcept>
#include <string_view>

#include "check.hpp"
#include "stream/log.hpp"
#include "stream/recording.hpp"

namespace ks = kinespec::stream;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const bool quiet = [] {
    ks::route_protobuf_log();  // as kinespec does
    ks::log_level() = ks::LogLevel::error;
    return true;
  }();
  (void)quiet;
  const std::string_view bytes(reinterpret_cast<const char*>(data), size);
  ks::Recording r;
  try {
    r = ks::parse_recording(bytes, "fuzz.kspec");
  } catch (const std::runtime_error&) {
    check(size < 8 || bytes.substr(0, 7) != "KSPECRC" || (bytes[7] != '1' && bytes[7] != '2'),
          "a good header was refused");
    return 0;
  }
  std::uint64_t at = 8, damaged = 0;
  for (const auto& d : r.damaged) {
    check(d.begin >= at && d.begin < d.end && d.end <= size, "damaged range out of order");
    check(d.records_before <= r.entries.size(), "records_before beyond the records read");
    damaged += d.end - d.begin;
    at = d.end;
  }
  check(8 + damaged + r.record_bytes == size, "records and damage do not cover the file");
  check(r.version == 2 || r.damaged.size() <= 1, "version 1 resumed after damage");
  (void)r.problems("fuzz.kspec");
  return 0;
}
