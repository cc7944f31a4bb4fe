#include "nkeys.hpp"

#include <sodium.h>

#include <cstdint>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <vector>

#include "datagram_keys.hpp"

namespace kinespec::stream::nats {

namespace {

constexpr unsigned char kUser = 20 << 3;  // 'U'
constexpr unsigned char kSeed = 18 << 3;  // 'S'
constexpr const char* kBase32 = "ABCDEFGHIJKLMNOPQRSTUVWXYZ234567";

std::uint16_t crc16(const unsigned char* p, std::size_t n) noexcept {  // XMODEM: 0x1021, 0
  std::uint16_t crc = 0;
  for (std::size_t i = 0; i < n; ++i) {
    crc ^= std::uint16_t(p[i]) << 8;
    for (int b = 0; b < 8; ++b) crc = (crc & 0x8000) ? std::uint16_t((crc << 1) ^ 0x1021) : std::uint16_t(crc << 1);
  }
  return crc;
}

std::string base32(const std::vector<unsigned char>& in) {
  std::string out;
  unsigned buffer = 0;
  int bits = 0;
  for (unsigned char c : in) {
    buffer = (buffer << 8) | c;
    bits += 8;
    while (bits >= 5) {
      out += kBase32[(buffer >> (bits - 5)) & 31];
      bits -= 5;
    }
  }
  if (bits > 0) out += kBase32[(buffer << (5 - bits)) & 31];
  return out;
}

bool unbase32(std::string_view in, std::vector<unsigned char>& out) {
  unsigned buffer = 0;
  int bits = 0;
  for (char c : in) {
    int v = -1;
    if (c >= 'A' && c <= 'Z') v = c - 'A';
    if (c >= '2' && c <= '7') v = c - '2' + 26;
    if (v < 0) return false;
    buffer = (buffer << 5) | unsigned(v);
    bits += 5;
    if (bits >= 8) {
      out.push_back(static_cast<unsigned char>(buffer >> (bits - 8)));
      bits -= 8;
    }
  }
  return true;
}

/// prefix bytes + raw + CRC-16 (little-endian), in base32.
std::string encode(std::vector<unsigned char> bytes) {
  const std::uint16_t crc = crc16(bytes.data(), bytes.size());
  bytes.push_back(static_cast<unsigned char>(crc & 0xFF));
  bytes.push_back(static_cast<unsigned char>(crc >> 8));
  return base32(bytes);
}

/// The raw bytes after `prefix` if `text` is such a key with a right checksum.
bool decode(std::string_view text, const std::vector<unsigned char>& prefix,
            std::array<unsigned char, 32>& raw) {
  std::vector<unsigned char> b;
  if (!unbase32(text, b) || b.size() != prefix.size() + 32 + 2) return false;
  for (std::size_t i = 0; i < prefix.size(); ++i)
    if (b[i] != prefix[i]) return false;
  const std::uint16_t crc = crc16(b.data(), b.size() - 2);
  if (b[b.size() - 2] != (crc & 0xFF) || b[b.size() - 1] != (crc >> 8)) return false;
  std::copy(b.begin() + std::ptrdiff_t(prefix.size()), b.begin() + std::ptrdiff_t(prefix.size()) + 32,
            raw.begin());
  return true;
}

const std::vector<unsigned char>& seed_prefix() {
  static const std::vector<unsigned char> p = {static_cast<unsigned char>(kSeed | (kUser >> 5)),
                                               static_cast<unsigned char>((kUser & 31) << 3)};
  return p;
}

void init_sodium() {
  if (sodium_init() < 0) throw std::runtime_error("libsodium cannot be initialised");
}

}  // namespace

UserNKey::UserNKey(const std::array<unsigned char, 32>& seed) : seed_(seed) {
  init_sodium();
  std::array<unsigned char, 32> pk{};
  crypto_sign_seed_keypair(pk.data(), secret_.data(), seed_.data());
  std::vector<unsigned char> b = {kUser};
  b.insert(b.end(), pk.begin(), pk.end());
  public_ = encode(std::move(b));
}

UserNKey UserNKey::generate() {
  init_sodium();
  std::array<unsigned char, 32> seed{};
  randombytes_buf(seed.data(), seed.size());
  return UserNKey(seed);
}

UserNKey UserNKey::from_text(std::string_view text, const std::string& where) {
  std::istringstream in{std::string(text)};
  for (std::string line; std::getline(in, line);) {
    while (!line.empty() && (line.back() == '\r' || line.back() == ' ')) line.pop_back();
    const auto start = line.find_first_not_of(' ');
    if (start == std::string::npos || line.compare(start, 2, "SU") != 0) continue;
    std::array<unsigned char, 32> raw{};
    if (!decode(std::string_view(line).substr(start), seed_prefix(), raw))
      throw std::runtime_error(where + ": its user NKey seed is damaged (checksum or length)");
    return UserNKey(raw);
  }
  throw std::runtime_error(where + ": holds no user NKey seed (a line \"SU...\"; kinespec keygen --nats DIR)");
}

UserNKey UserNKey::load(const std::string& path) {
  require_private_key_file(path);
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error(path + ": cannot open the NKey seed file");
  std::ostringstream text;
  text << in.rdbuf();
  return from_text(text.str(), path);
}

std::string UserNKey::seed_text() const {
  std::vector<unsigned char> b = seed_prefix();
  b.insert(b.end(), seed_.begin(), seed_.end());
  return encode(std::move(b));
}

std::array<unsigned char, 64> UserNKey::sign(std::string_view message) const {
  std::array<unsigned char, 64> sig{};
  crypto_sign_detached(sig.data(), nullptr, reinterpret_cast<const unsigned char*>(message.data()),
                       message.size(), secret_.data());
  return sig;
}

bool is_user_public_key(std::string_view key) noexcept {
  std::array<unsigned char, 32> raw{};
  try {
    return decode(key, {kUser}, raw);
  } catch (...) {
    return false;
  }
}

}  // namespace kinespec::stream::nats
