#include "signed_input.hpp"

#include "stream/log.hpp"
#include "stream/transport.hpp"

namespace kinespec::node {

using stream::log;
using stream::LogLevel;

SignedDatagrams::SignedDatagrams(const std::string& key_file)
    : key_file_(key_file), window_(stream::now_ns()) {
  if (!key_file.empty()) keys_ = stream::DatagramKeys::load(key_file);  // (refuses a key others can read)
}

std::optional<std::string_view> SignedDatagrams::open(std::string_view datagram,
                                                      std::uint64_t receive_ns,
                                                      std::string_view where) {
  if (keys_.empty()) return datagram;
  if (const auto s = keys_.open(datagram)) {
    if (window_.take(*s, receive_ns)) return s->envelope;
    replayed_.fetch_add(1, std::memory_order_relaxed);
    if (!warned_replayed_)
      log(LogLevel::warn, std::string(where) + ": dropping a signed datagram of key " +
                              keys_.name(s->key) +
                              " that came before or is not fresh (a replay, or a sender whose "
                              "clock is more than 5 s off); further ones are only counted");
    warned_replayed_ = true;
    return std::nullopt;
  }
  unauthenticated_.fetch_add(1, std::memory_order_relaxed);
  if (!warned_unauthenticated_)
    log(LogLevel::warn, std::string(where) +
                            ": dropping datagrams that are not signed with a key of " + key_file_ +
                            "; further drops are only counted (see the status topic)");
  warned_unauthenticated_ = true;
  return std::nullopt;
}

}  // namespace kinespec::node
