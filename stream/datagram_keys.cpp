#include "datagram_keys.hpp"

#include <sodium.h>
#include <sys/stat.h>

#include <cstdio>
#include <cstring>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include "wire.hpp"

namespace kinespec::stream {
namespace {

void init_sodium() {
  if (sodium_init() < 0) throw std::runtime_error("libsodium failed to initialise");
}

}  // namespace

DatagramKeys DatagramKeys::load(const std::string& path) {
  init_sodium();
  require_private_key_file(path);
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

namespace {
constexpr std::size_t kFieldBytes = 3 * 8;  // sender, counter, clock
void put_u64(unsigned char* out, std::uint64_t v) noexcept {
  for (int i = 0; i < 8; ++i) out[i] = static_cast<unsigned char>(v >> (8 * i));
}
std::uint64_t get_u64(const unsigned char* in) noexcept {
  std::uint64_t v = 0;
  for (int i = 7; i >= 0; --i) v = v << 8 | in[i];
  return v;
}
}  // namespace

void DatagramKeys::tag(const Key& k, std::string_view envelope, const unsigned char* fields,
                       unsigned char* out) noexcept {
  crypto_generichash_state st;
  crypto_generichash_init(&st, k.key.data(), k.key.size(), kTagBytes);
  crypto_generichash_update(&st, reinterpret_cast<const unsigned char*>(envelope.data()),
                            envelope.size());
  crypto_generichash_update(&st, k.id.data(), k.id.size());
  crypto_generichash_update(&st, fields, kFieldBytes);
  crypto_generichash_final(&st, out, kTagBytes);
}

std::optional<DatagramKeys::Signed> DatagramKeys::open(std::string_view d) const noexcept {
  if (d.size() < kTrailerBytes) return std::nullopt;
  const std::string_view envelope = d.substr(0, d.size() - kTrailerBytes);
  const auto* id = reinterpret_cast<const unsigned char*>(d.data() + envelope.size());
  const unsigned char* fields = id + kIdBytes;
  for (std::size_t i = 0; i < keys_.size(); ++i) {
    const Key& k = keys_[i];
    if (std::memcmp(k.id.data(), id, kIdBytes) != 0) continue;
    unsigned char t[kTagBytes];
    tag(k, envelope, fields, t);
    if (sodium_memcmp(t, fields + kFieldBytes, kTagBytes) != 0) return std::nullopt;
    return Signed{envelope, i, get_u64(fields), get_u64(fields + 8), get_u64(fields + 16)};
  }
  return std::nullopt;
}

void DatagramKeys::sign(std::string& d) {
  const Key& k = keys_.at(0);
  while (sender_ == 0) randombytes_buf(&sender_, sizeof sender_);
  unsigned char fields[kFieldBytes];
  put_u64(fields, sender_);
  put_u64(fields + 8, counter_++);
  put_u64(fields + 16, now_ns());  // CLOCK_REALTIME, as the node's receive times
  unsigned char t[kTagBytes];
  tag(k, d, fields, t);
  d.append(reinterpret_cast<const char*>(k.id.data()), kIdBytes);
  d.append(reinterpret_cast<const char*>(fields), kFieldBytes);
  d.append(reinterpret_cast<const char*>(t), kTagBytes);
}

bool ReplayWindow::take(const DatagramKeys::Signed& s, std::uint64_t now_ns) {
  const std::uint64_t t = s.clock_ns;
  if (t + kMaxSkewNs < now_ns || t > now_ns + kMaxSkewNs || t + kMaxSkewNs < started_ns_)
    return false;  // stale, from the future, or from before this node started
  const auto key = std::make_pair(s.key, s.sender);
  auto it = senders_.find(key);
  if (it == senders_.end()) {
    if (senders_.size() >= kMaxSenders)  // forget the idle ones first
      std::erase_if(senders_,
                    [&](const auto& e) { return e.second.last_ns + 60'000'000'000ull < now_ns; });
    if (senders_.size() >= kMaxSenders) return false;
    it = senders_.emplace(key, Sender{}).first;
    it->second.highest = s.counter;
    it->second.seen[0] = 1;
    it->second.last_ns = now_ns;
    return true;
  }
  Sender& w = it->second;
  w.last_ns = now_ns;
  if (s.counter > w.highest) {  // shift the window up
    const std::uint64_t shift = s.counter - w.highest;
    if (shift >= kWindow) {
      w.seen.fill(0);
    } else {
      const std::size_t words = std::size_t(shift / 64), bits = std::size_t(shift % 64);
      for (std::size_t i = w.seen.size(); i-- > 0;) {
        std::uint64_t v = i >= words ? w.seen[i - words] << bits : 0;
        if (bits && i > words) v |= w.seen[i - words - 1] >> (64 - bits);
        w.seen[i] = v;
      }
    }
    w.highest = s.counter;
    w.seen[0] |= 1;
    return true;
  }
  const std::uint64_t back = w.highest - s.counter;
  if (back >= kWindow) return false;  // too old to know: refused
  std::uint64_t& word = w.seen[back / 64];
  const std::uint64_t bit = std::uint64_t(1) << (back % 64);
  if (word & bit) return false;  // seen: a replay
  word |= bit;
  return true;
}

void require_private_key_file(const std::string& path) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0 || !(st.st_mode & 077)) return;  // (open() says what is wrong)
  char mode[8];
  std::snprintf(mode, sizeof mode, "%03o", unsigned(st.st_mode & 0777));
  throw std::runtime_error(path + ": a secret key readable or writable by others (mode " + mode +
                           "); chmod 600 " + path);
}

}  // namespace kinespec::stream
