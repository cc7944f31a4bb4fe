#pragma once
/// \file nkeys.hpp
/// NATS user NKeys (Ed25519 key pairs in NATS's text form), written here from the NKeys
/// description: a key is a prefix, the 32 raw bytes and a CRC-16 (XMODEM, little-endian) over
/// both, in base32 (RFC 4648, no padding). A user's public key has the prefix byte 20 << 3
/// ("U..."), its seed the two bytes (18 << 3 | 20 >> 5, (20 & 31) << 3) ("SU..."). A client
/// proves it holds the seed by signing the server's nonce (Ed25519, libsodium). Pure functions
/// and a value type, any thread.

#include <array>
#include <string>
#include <string_view>

namespace kinespec::stream::nats {

class UserNKey {
 public:
  /// A new key pair from the system's random source.
  [[nodiscard]] static UserNKey generate();
  /// From a seed's text ("SU..."): a seed file's first line that is one, or the seed of a
  /// credentials file (between its "BEGIN USER NKEY SEED" lines). Throws std::runtime_error
  /// naming `where` when there is none or its checksum is wrong.
  [[nodiscard]] static UserNKey from_text(std::string_view text, const std::string& where);
  /// From a file (refused when others than its owner can read it, as every secret key).
  [[nodiscard]] static UserNKey load(const std::string& path);

  [[nodiscard]] std::string seed_text() const;        ///< "SU..." (58 characters)
  [[nodiscard]] const std::string& public_key() const noexcept { return public_; }  ///< "U..."
  /// The Ed25519 signature of `message` (the server's nonce).
  [[nodiscard]] std::array<unsigned char, 64> sign(std::string_view message) const;

 private:
  explicit UserNKey(const std::array<unsigned char, 32>& seed);
  std::array<unsigned char, 32> seed_{};
  std::array<unsigned char, 64> secret_{};  // libsodium's: seed, then public key
  std::string public_;
};

/// Whether `key` is a user's public NKey in text form (prefix, length and checksum).
[[nodiscard]] bool is_user_public_key(std::string_view key) noexcept;

}  // namespace kinespec::stream::nats
