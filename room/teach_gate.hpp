#pragma once
/// \file teach_gate.hpp
/// Who may teach through the dashboard's page (dashboard --control). The page reads labels
/// without any credential; changing the room's model or its teaching session (examples, train,
/// roll back) needs the dashboard's teaching token, which the page offers when its WebSocket
/// opens (`/ws?teach=TOKEN`, taken from the URL the dashboard prints: `#teach=TOKEN`). A page
/// beyond this machine may teach only when the dashboard was told so (--remote-teach): a
/// dashboard served to the network is read-only there by default. CURVE keys stay the node's
/// own door; this is the page's.
/// Pure: no sockets, any thread.

#include <boost/asio/ip/address.hpp>
#include <string>
#include <string_view>

namespace kinespec::room {

class TeachGate {
 public:
  /// No teaching at all (a dashboard without --control): every page is read-only.
  TeachGate() = default;
  /// Teaching with `token` (kTokenChars of [0-9a-f]); `remote`: pages beyond loopback too.
  /// Throws std::invalid_argument for a token of another form.
  TeachGate(std::string token, bool remote);

  enum class Verdict {
    read_only,      ///< no token offered, or no teaching here: the page reads only
    teacher,        ///< the right token from a place allowed to teach
    wrong_token,    ///< a token that is not this dashboard's (refused: 403, counted)
    not_from_here,  ///< the right token from beyond loopback without --remote-teach (403)
  };
  /// What a page that offers `offered` ("" for none) from `peer` may do.
  [[nodiscard]] Verdict judge(std::string_view offered,
                              const boost::asio::ip::address& peer) const noexcept;
  [[nodiscard]] bool enabled() const noexcept { return !token_.empty(); }
  [[nodiscard]] bool remote() const noexcept { return remote_; }
  [[nodiscard]] const std::string& token() const noexcept { return token_; }

  static constexpr std::size_t kTokenChars = 32;  ///< 128 bits in hex
  /// A new token: 128 bits from the system's random source (libsodium).
  [[nodiscard]] static std::string make_token();
  /// The token in `path` (its first line; --teach-token-file), refused when others than its
  /// owner may read it or when it is no token (std::runtime_error naming the file).
  [[nodiscard]] static std::string load_token(const std::string& path);
  /// The `teach` parameter of a request target's query ("/ws?teach=abc" -> "abc"), "" if none.
  [[nodiscard]] static std::string_view offered(std::string_view target) noexcept;

 private:
  std::string token_;
  bool remote_ = false;
};

/// True for 127.0.0.0/8, ::1 and IPv4-mapped loopback.
[[nodiscard]] bool is_loopback_peer(const boost::asio::ip::address& a) noexcept;

}  // namespace kinespec::room
