#pragma once
/// \file datagram_keys.hpp
/// Keyed authentication of UDP datagrams (node --udp-key, replay --udp-key).
///
/// A signed datagram is the Envelope's bytes followed by a 24-byte trailer: the key's id (8
/// bytes: BLAKE2b-64 of the key) and a tag (16 bytes: keyed BLAKE2b-128 of the envelope and the
/// id, libsodium's crypto_generichash). The node accepts a datagram only if its id names a key of
/// its key file and the tag is right (compared in constant time); anything else is dropped and
/// counted as `unauthenticated`. What the tag does not cover: secrecy (frames travel in clear)
/// and replay of a captured datagram, which the stream's sequence numbers turn into a
/// `duplicate` or `late` drop.
///
/// Key file: one key a line, `NAME HEX` with 64 hex digits (32 bytes); `#` starts a comment.
/// `kinespec keygen --udp-key FILE NAME` appends one. A sender signs with the first key of its
/// file; the node accepts every key of its file (one per sender: a leaked key is revoked by
/// deleting its line).

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace kinespec::stream {

class DatagramKeys {
 public:
  static constexpr std::size_t kKeyBytes = 32, kIdBytes = 8, kTagBytes = 16;
  static constexpr std::size_t kTrailerBytes = kIdBytes + kTagBytes;

  DatagramKeys() = default;
  /// Reads a key file. Throws std::runtime_error naming the file and line of what is wrong.
  [[nodiscard]] static DatagramKeys load(const std::string& path);
  /// A new random key as a key-file line for `name`.
  [[nodiscard]] static std::string generate_line(const std::string& name);

  [[nodiscard]] bool empty() const noexcept { return keys_.empty(); }
  [[nodiscard]] std::size_t size() const noexcept { return keys_.size(); }
  [[nodiscard]] const std::string& name(std::size_t i) const { return keys_[i].name; }

  /// The envelope bytes of a datagram signed with one of the keys, or nothing.
  [[nodiscard]] std::optional<std::string_view> open(std::string_view datagram) const noexcept;
  /// Appends the trailer of the first key to `datagram` (which holds an envelope).
  void sign(std::string& datagram) const;

 private:
  struct Key {
    std::string name;
    std::array<unsigned char, kKeyBytes> key;
    std::array<unsigned char, kIdBytes> id;
  };
  static void tag(const Key& k, std::string_view envelope, unsigned char* out) noexcept;
  std::vector<Key> keys_;
};

/// A warning if the key file can be read by others than its owner (empty if not).
[[nodiscard]] std::string key_file_warning(const std::string& path);

}  // namespace kinespec::stream
