// libFuzzer target, differential: the routing id peek_stream_id reads without parsing against
// the id protobuf parses. Wherever protobuf accepts an Envelope with a body, peek must give the
// same id or give up (empty: the node then refuses the message as unroutable unless the parsed
// id is empty too); it must never give a different non-empty id.
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string_view>

#include "stream/log.hpp"
#include "stream/wire.hpp"

namespace ks = kinespec::stream;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const bool quiet = [] {
    ks::route_protobuf_log();
    ks::log_level() = ks::LogLevel::error;
    return true;
  }();
  (void)quiet;
  const std::string_view bytes(reinterpret_cast<const char*>(data), size);
  const std::string_view peeked = ks::peek_stream_id(bytes);
  kinespec::wire::Envelope env;
  if (!env.ParseFromArray(data, static_cast<int>(size))) return 0;
  const std::string* parsed = env.has_description() ? &env.description().stream_id()
                              : env.has_frame()     ? &env.frame().stream_id()
                                                    : nullptr;
  if (!parsed) return 0;
  if (!peeked.empty() && peeked != *parsed) {
    std::fprintf(stderr, "peek '%.*s' != parsed '%s'\n", int(peeked.size()), peeked.data(),
                 parsed->c_str());
    std::abort();
  }
  return 0;
}
