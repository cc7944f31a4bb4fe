#include "teach_gate.hpp"

#include <sodium.h>

#include <fstream>
#include <stdexcept>

#include "stream/datagram_keys.hpp"

namespace kinespec::room {

namespace {
bool is_token(std::string_view t) noexcept {
  if (t.size() != TeachGate::kTokenChars) return false;
  for (char c : t)
    if (!((c >= '0' && c <= '9') || (c >= 'a' && c <= 'f'))) return false;
  return true;
}
}  // namespace

TeachGate::TeachGate(std::string token, bool remote) : token_(std::move(token)), remote_(remote) {
  if (!is_token(token_))
    throw std::invalid_argument("a teaching token is " + std::to_string(kTokenChars) +
                                " characters of 0-9 a-f");
}

bool is_loopback_peer(const boost::asio::ip::address& a) noexcept {
  if (a.is_v4()) return a.to_v4().is_loopback();
  const auto v6 = a.to_v6();
  if (v6.is_v4_mapped())
    return boost::asio::ip::make_address_v4(boost::asio::ip::v4_mapped, v6).is_loopback();
  return v6.is_loopback();
}

TeachGate::Verdict TeachGate::judge(std::string_view offered,
                                    const boost::asio::ip::address& peer) const noexcept {
  if (token_.empty() || offered.empty()) return Verdict::read_only;
  // (compared in constant time: the answer's timing says nothing of how much matched)
  if (offered.size() != token_.size() ||
      sodium_memcmp(offered.data(), token_.data(), token_.size()) != 0)
    return Verdict::wrong_token;
  if (!remote_ && !is_loopback_peer(peer)) return Verdict::not_from_here;
  return Verdict::teacher;
}

std::string TeachGate::make_token() {
  if (sodium_init() < 0) throw std::runtime_error("libsodium cannot be initialised");
  unsigned char raw[kTokenChars / 2];
  randombytes_buf(raw, sizeof raw);
  std::string hex(kTokenChars + 1, '\0');
  sodium_bin2hex(hex.data(), hex.size(), raw, sizeof raw);
  hex.resize(kTokenChars);
  return hex;
}

std::string TeachGate::load_token(const std::string& path) {
  stream::require_private_key_file(path);
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path + ": cannot read the teaching token");
  std::string line;
  std::getline(in, line);
  while (!line.empty() && (line.back() == '\r' || line.back() == ' ')) line.pop_back();
  if (!is_token(line))
    throw std::runtime_error(path + ": its first line is no teaching token (" +
                             std::to_string(kTokenChars) +
                             " characters of 0-9 a-f; kinespec keygen --teach-token FILE)");
  return line;
}

std::string_view TeachGate::offered(std::string_view target) noexcept {
  const auto q = target.find('?');
  if (q == std::string_view::npos) return {};
  std::string_view query = target.substr(q + 1);
  while (!query.empty()) {
    const auto amp = query.find('&');
    const std::string_view item = query.substr(0, amp);
    if (item.substr(0, 6) == "teach=") return item.substr(6);
    if (amp == std::string_view::npos) break;
    query.remove_prefix(amp + 1);
  }
  return {};
}

}  // namespace kinespec::room
