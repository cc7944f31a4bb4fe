#pragma once
/// \file datagram_keys.hpp
/// Keyed authentication of UDP datagrams (node --udp-key, replay --udp-key).
///
/// A signed datagram is the Envelope's bytes followed by a 48-byte trailer: the key's id (8
/// bytes: BLAKE2b-64 of the key), the sender's id (8 random bytes, new for every sending
/// process), its counter (8 bytes, little-endian, 0, 1, 2, ... per datagram), its clock (8 bytes,
/// CLOCK_REALTIME ns, little-endian) and a tag (16 bytes: keyed BLAKE2b-128 of the envelope, the
/// key id, sender id, counter and clock; libsodium's crypto_generichash). The node accepts a
/// datagram only if its id names a key of its key file and the tag is right (compared in
/// constant time), else `unauthenticated`; then only once and fresh (ReplayWindow), else
/// `replayed`. What the tag does not cover: secrecy (frames travel in clear).
///
/// Key file: one key a line, `NAME HEX` with 64 hex digits (32 bytes); `#` starts a comment.
/// It must be readable and writable by its owner only (mode 600; load() refuses it otherwise).
/// `kinespec keygen --udp-key FILE NAME` appends one. A sender signs with the first key of its
/// file; the node accepts every key of its file (one per sender: a leaked key is revoked by
/// deleting its line).

#include <array>
#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace kinespec::stream {

class DatagramKeys {
 public:
  static constexpr std::size_t kKeyBytes = 32, kIdBytes = 8, kTagBytes = 16;
  static constexpr std::size_t kTrailerBytes = kIdBytes + 3 * 8 + kTagBytes;

  /// What a valid trailer says besides the envelope.
  struct Signed {
    std::string_view envelope;
    std::size_t key = 0;  ///< index in the key file
    std::uint64_t sender = 0, counter = 0, clock_ns = 0;
  };

  DatagramKeys() = default;
  /// Reads a key file. Throws std::runtime_error naming the file and line of what is wrong.
  [[nodiscard]] static DatagramKeys load(const std::string& path);
  /// A new random key as a key-file line for `name`.
  [[nodiscard]] static std::string generate_line(const std::string& name);

  [[nodiscard]] bool empty() const noexcept { return keys_.empty(); }
  [[nodiscard]] std::size_t size() const noexcept { return keys_.size(); }
  [[nodiscard]] const std::string& name(std::size_t i) const { return keys_[i].name; }

  /// The envelope of a datagram signed with one of the keys (and what its trailer says), or
  /// nothing.
  [[nodiscard]] std::optional<Signed> open(std::string_view datagram) const noexcept;
  /// Appends the trailer of the first key to `datagram` (which holds an envelope): this
  /// object's sender id (drawn at its first signature), its next counter, the clock now.
  void sign(std::string& datagram);

 private:
  struct Key {
    std::string name;
    std::array<unsigned char, kKeyBytes> key;
    std::array<unsigned char, kIdBytes> id;
  };
  static void tag(const Key& k, std::string_view envelope, const unsigned char* fields,
                  unsigned char* out) noexcept;
  std::vector<Key> keys_;
  std::uint64_t sender_ = 0, counter_ = 0;
};

/// The node's memory of signed datagrams (the DTLS/IPsec anti-replay window), per key and
/// sender: the highest counter seen and which of the 1024 below it came. A datagram is taken
/// once: a counter seen already, or more than 1024 below the highest, is refused. And only
/// fresh: its clock within kMaxSkew of the node's, and not before the node started (less the
/// skew), so what was captured before a restart of the node is refused after it too. Clock
/// assumption: sender and node clocks agree within kMaxSkew (NTP does far better). Senders
/// idle for a minute are forgotten (their next datagram must be fresh anyway); at most
/// kMaxSenders are remembered, new ones beyond are refused.
class ReplayWindow {
 public:
  static constexpr std::uint64_t kMaxSkewNs = 5'000'000'000ull;
  static constexpr std::size_t kWindow = 1024, kMaxSenders = 4096;
  explicit ReplayWindow(std::uint64_t started_ns) : started_ns_(started_ns) {}
  /// Whether to take the datagram (and remember it). `now_ns`: CLOCK_REALTIME.
  [[nodiscard]] bool take(const DatagramKeys::Signed& s, std::uint64_t now_ns);

 private:
  struct Sender {
    std::uint64_t highest = 0;
    std::array<std::uint64_t, kWindow / 64> seen{};  // bit k: highest - k came
    std::uint64_t last_ns = 0;
  };
  std::uint64_t started_ns_;
  std::map<std::pair<std::size_t, std::uint64_t>, Sender> senders_;
};

/// Throws std::runtime_error if the secret key file `path` can be read or written by others
/// than its owner (group or others: as ssh refuses such keys), naming the file and the fix.
void require_private_key_file(const std::string& path);

}  // namespace kinespec::stream
