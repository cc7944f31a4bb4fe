#include "datagram_keys.hpp"

#include <sodium.h>
#include <sys/stat.h>

#include <cstring>
#include <fstream>
#include <sstream>
#include <stdexcept>

namespace kinespec::stream {
namespace {

void init_sodium() {
  if (sodium_init() < 0) throw std::runtime_error("libsodium failed to initialise");
}

}  // namespace

DatagramKeys DatagramKeys::load(const std::string& path) {
  init_sodium();
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path + ": cannot open the key file");
  DatagramKeys out;
  std::string line;
  for (int no = 1; std::getline(in, line); ++no) {
    const auto at = [&](const std::string& what) {
      return std::runtime_error(path + ":" + std::to_string(no) + ": " + what);
    };
    if (const auto hash = line.find('#'); hash != std::string::npos) line.resize(hash);
    std::istringstream ls(line);
    std::string name, hex, extra;
    if (!(ls >> name)) continue;
    if (!(ls >> hex) || (ls >> extra)) throw at("expected NAME HEX (64 hex digits)");
    Key k{name, {}, {}};
    std::size_t n = 0;
    if (hex.size() != 2 * kKeyBytes ||
        sodium_hex2bin(k.key.data(), k.key.size(), hex.data(), hex.size(), nullptr, &n, nullptr) !=
            0 ||
        n != kKeyBytes)
      throw at("key of '" + name + "' is not 64 hex digits");
    for (const auto& o : out.keys_)
      if (o.name == name) throw at("key name '" + name + "' given twice");
    crypto_generichash(k.id.data(), k.id.size(), k.key.data(), k.key.size(), nullptr, 0);
    out.keys_.push_back(std::move(k));
  }
  if (out.keys_.empty()) throw std::runtime_error(path + ": no key in the key file");
  return out;
}

std::string DatagramKeys::generate_line(const std::string& name) {
  init_sodium();
  std::array<unsigned char, kKeyBytes> key;
  randombytes_buf(key.data(), key.size());
  char hex[2 * kKeyBytes + 1];
  sodium_bin2hex(hex, sizeof hex, key.data(), key.size());
  sodium_memzero(key.data(), key.size());
  return name + " " + hex + "\n";
}

void DatagramKeys::tag(const Key& k, std::string_view envelope, unsigned char* out) noexcept {
  crypto_generichash_state st;
  crypto_generichash_init(&st, k.key.data(), k.key.size(), kTagBytes);
  crypto_generichash_update(&st, reinterpret_cast<const unsigned char*>(envelope.data()),
                            envelope.size());
  crypto_generichash_update(&st, k.id.data(), k.id.size());
  crypto_generichash_final(&st, out, kTagBytes);
}

std::optional<std::string_view> DatagramKeys::open(std::string_view d) const noexcept {
  if (d.size() < kTrailerBytes) return std::nullopt;
  const std::string_view envelope = d.substr(0, d.size() - kTrailerBytes);
  const auto* id = reinterpret_cast<const unsigned char*>(d.data() + envelope.size());
  for (const Key& k : keys_) {
    if (std::memcmp(k.id.data(), id, kIdBytes) != 0) continue;
    unsigned char t[kTagBytes];
    tag(k, envelope, t);
    if (sodium_memcmp(t, id + kIdBytes, kTagBytes) == 0) return envelope;
    return std::nullopt;
  }
  return std::nullopt;
}

void DatagramKeys::sign(std::string& d) const {
  const Key& k = keys_.at(0);
  unsigned char t[kTagBytes];
  tag(k, d, t);
  d.append(reinterpret_cast<const char*>(k.id.data()), kIdBytes);
  d.append(reinterpret_cast<const char*>(t), kTagBytes);
}

std::string key_file_warning(const std::string& path) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0 || !(st.st_mode & 077)) return {};
  return path + ": key file readable by group or others (chmod 600 " + path + ")";
}

}  // namespace kinespec::stream
