#pragma once
/// \file curve.hpp
/// ZeroMQ CURVE (libzmq's built-in encryption and authentication, RFC 26) for the node's PUB
/// output and PULL inputs, and the clients that connect to them (docs/security.md).
///
/// Key files are made by `kinespec keygen --curve BASE`: BASE.key holds the secret key and
/// BASE.pub the public key, 40 Z85 characters each on one line. A server (the node) knows its
/// secret key and an allow-list of client public keys (files of one key a line, optionally
/// followed by a name; lines starting with `#` are comments);
/// a client knows its own key pair and the server's public key. A client whose key is not on the
/// list is refused during the handshake (ZAP, RFC 27) and never receives a byte of data.

#include <atomic>
#include <cstdint>
#include <mutex>
#include <string>
#include <thread>
#include <vector>
#include <zmq.hpp>

namespace kinespec::stream {

struct CurveKeyPair {
  std::string public_key, secret_key;  ///< Z85, 40 characters each
};

/// Reads a secret key file (BASE.key) and derives its public key. Throws std::runtime_error
/// naming the file (and line) of what is wrong.
[[nodiscard]] CurveKeyPair load_curve_secret(const std::string& path);
/// Reads a public key file (BASE.pub): its one key.
[[nodiscard]] std::string load_curve_public(const std::string& path);

struct AllowedKey {
  std::string public_key;  ///< Z85
  std::string where;       ///< FILE:LINE it came from (names the client in logs)
};
/// Every key of every allow-list file.
[[nodiscard]] std::vector<AllowedKey> load_curve_allow(const std::vector<std::string>& files);

/// What a client needs to connect to a CURVE server; empty `server_public` = no CURVE.
struct CurveClient {
  CurveKeyPair mine;
  std::string server_public;
  [[nodiscard]] bool enabled() const noexcept { return !server_public.empty(); }
  /// --curve-server FILE.pub and --curve-key FILE.key as the client tools take them (both or
  /// neither). Throws std::runtime_error naming a file that cannot be read.
  [[nodiscard]] static CurveClient load(const std::string& server_pub_file,
                                        const std::string& key_file);
};

/// Makes `sock` a CURVE server with `mine` (before it binds).
void make_curve_server(zmq::socket_t& sock, const CurveKeyPair& mine);
/// Makes `sock` a CURVE client of the server whose public key is `server_public` (before it
/// connects).
void make_curve_client(zmq::socket_t& sock, const CurveClient& c);

/// The ZAP handler of a context: accepts CURVE clients whose public key is on the list and
/// refuses every other (logging the first refusal of each address). Create it before the
/// context's CURVE servers bind; it runs on a thread of its own until destroyed.
class ZapAllowList {
 public:
  ZapAllowList(zmq::context_t& ctx, std::vector<AllowedKey> allowed);
  ~ZapAllowList();
  ZapAllowList(const ZapAllowList&) = delete;
  ZapAllowList& operator=(const ZapAllowList&) = delete;
  [[nodiscard]] std::uint64_t accepted() const noexcept { return accepted_.load(); }
  /// Clients refused: by key (ZAP), and handshakes refused on watched sockets because the
  /// client does not use CURVE.
  [[nodiscard]] std::uint64_t refused() const noexcept { return refused_.load(); }
  /// Counts and logs (once per socket) the clients of the CURVE server `sock` that do not use
  /// CURVE: libzmq refuses them in the greeting, before it asks ZAP, so the handler never
  /// hears of them; a socket monitor does. `name` names the socket in the log. Call from the
  /// thread that owns `sock`, after it is made a CURVE server.
  void watch(zmq::socket_t& sock, const std::string& name);

 private:
  struct Watched {
    zmq::socket_t monitor;  // PAIR, connected to the watched socket's monitor
    std::string name;
  };
  void serve(zmq::socket_t& rep);
  zmq::context_t& ctx_;
  std::vector<AllowedKey> allowed_;  // public keys as 32 raw bytes in .public_key
  std::mutex watch_mutex_;
  std::vector<Watched> to_watch_;  // handed to the handler's thread, which connects to them
  std::atomic<bool> stop_{false};
  std::atomic<std::uint64_t> accepted_{0}, refused_{0};
  std::thread thread_;
};

/// Whether a ZeroMQ endpoint (tcp://HOST:PORT, ipc://, inproc://) or a UDP HOST:PORT can only be
/// reached from this machine (loopback addresses, localhost, ipc, inproc).
[[nodiscard]] bool is_local_endpoint(const std::string& endpoint);

}  // namespace kinespec::stream
