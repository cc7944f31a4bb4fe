#pragma once
/// \file signed_input.hpp
/// UDP datagrams signed with a sender's key (--udp-key; docs/security.md): what of a datagram
/// may be taken. Without keys every datagram is taken whole; with them only the envelope of one
/// whose tag is right for a key of the file and that is fresh and not seen before
/// (stream::ReplayWindow); the rest are counted as unauthenticated or replayed, the first of each
/// logged. The node and `kinespec record` take their UDP input through it. The receiving
/// thread's; the counters may be read from any thread.

#include <atomic>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

#include "stream/datagram_keys.hpp"
#include "stream/wire.hpp"

namespace kinespec::node {

class SignedDatagrams {
 public:
  /// Only datagrams signed with a key of `key_file` (refused if others may read it); "": every
  /// datagram taken as it is.
  explicit SignedDatagrams(const std::string& key_file = "");

  [[nodiscard]] bool enabled() const noexcept { return !keys_.empty(); }
  [[nodiscard]] const std::string& key_file() const noexcept { return key_file_; }
  /// The bytes of `datagram` to take (received at receive_ns on `where`, for the log), or
  /// nothing: counted, and the first of each reason logged.
  [[nodiscard]] std::optional<std::string_view> open(std::string_view datagram,
                                                     std::uint64_t receive_ns,
                                                     std::string_view where);
  [[nodiscard]] std::uint64_t unauthenticated() const noexcept { return unauthenticated_.load(); }
  [[nodiscard]] std::uint64_t replayed() const noexcept { return replayed_.load(); }

 private:
  std::string key_file_;
  stream::DatagramKeys keys_;
  stream::ReplayWindow window_{0};
  std::atomic<std::uint64_t> unauthenticated_{0}, replayed_{0};
  bool warned_unauthenticated_ = false, warned_replayed_ = false;
};

}  // namespace kinespec::node
