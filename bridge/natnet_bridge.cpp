#include "natnet_bridge.hpp"

#include <arpa/inet.h>
#include <netdb.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstring>
#include <optional>
#include <thread>
#include <unordered_map>

#include "bridge_loop.hpp"
#include "natnet.hpp"
#include "stream/log.hpp"
#include "stream/wire.hpp"

namespace kinespec::bridge {

namespace {

using steady = std::chrono::steady_clock;
using stream::log;
using stream::LogLevel;

/// A UDP socket (RAII).
class Udp {
 public:
  Udp() : fd_(::socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0)) {
    if (fd_ < 0) throw std::runtime_error(std::string("bridge: socket: ") + std::strerror(errno));
    // 20 skeletons at 240 Hz are ~7 MB/s: 8 MiB ride out a stall of the bridge of ~1 s
    // (SO_RCVBUFFORCE as root; otherwise net.core.rmem_max caps SO_RCVBUF)
    const int bytes = 8 << 20;
    if (::setsockopt(fd_, SOL_SOCKET, SO_RCVBUFFORCE, &bytes, sizeof bytes) != 0)
      ::setsockopt(fd_, SOL_SOCKET, SO_RCVBUF, &bytes, sizeof bytes);
  }
  Udp(const Udp&) = delete;
  Udp& operator=(const Udp&) = delete;
  ~Udp() { ::close(fd_); }
  [[nodiscard]] int fd() const noexcept { return fd_; }

  /// Binds `port` on the interface `local` (network order; INADDR_ANY for every one).
  void bind_port(std::uint32_t local, std::uint16_t port, bool shared) {
    const int one = 1;
    if (shared) ::setsockopt(fd_, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);  // multicast
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = local;
    a.sin_port = htons(port);
    if (::bind(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0)
      throw std::runtime_error("bridge: cannot bind UDP port " + std::to_string(port) + ": " +
                               std::strerror(errno));
  }
  /// Joins `group` on the interface `local` (network order; INADDR_ANY: the kernel's choice).
  void join(const std::string& group, std::uint32_t local) {
    ip_mreq m{};
    if (::inet_pton(AF_INET, group.c_str(), &m.imr_multiaddr) != 1)
      throw std::runtime_error("bridge: --multicast " + group + " is not an IPv4 address");
    m.imr_interface.s_addr = local;
    if (::setsockopt(fd_, IPPROTO_IP, IP_ADD_MEMBERSHIP, &m, sizeof m) != 0)
      throw std::runtime_error("bridge: cannot join " + group + ": " + std::strerror(errno));
  }
  void send_to(const sockaddr_in& to, std::string_view b) {
    (void)::sendto(fd_, b.data(), b.size(), 0, reinterpret_cast<const sockaddr*>(&to), sizeof to);
  }
  /// One datagram if there is one (non-blocking), else empty; `from`: its sender.
  std::optional<std::string_view> receive(sockaddr_in& from) {
    socklen_t len = sizeof from;
    const ssize_t n =
        ::recvfrom(fd_, buf_, sizeof buf_, MSG_DONTWAIT, reinterpret_cast<sockaddr*>(&from), &len);
    if (n < 0) return std::nullopt;
    return std::string_view(buf_, std::size_t(n));
  }

 private:
  int fd_;
  char buf_[65536];
};

/// `host` as an IPv4 address; std::nullopt with `why` when it does not resolve (yet).
std::optional<sockaddr_in> resolve(const std::string& host, std::uint16_t port, std::string& why) {
  addrinfo hints{};
  hints.ai_family = AF_INET;
  hints.ai_socktype = SOCK_DGRAM;
  addrinfo* res = nullptr;
  if (const int e = ::getaddrinfo(host.c_str(), nullptr, &hints, &res)) {
    why = "cannot resolve " + host + ": " + gai_strerror(e);
    return std::nullopt;
  }
  sockaddr_in a = *reinterpret_cast<sockaddr_in*>(res->ai_addr);
  ::freeaddrinfo(res);
  a.sin_port = htons(port);
  return a;
}

/// Waits up to `ms` for either socket; returns which are readable.
std::pair<bool, bool> wait(const Udp& a, const Udp& b, int ms) {
  pollfd p[2] = {{a.fd(), POLLIN, 0}, {b.fd(), POLLIN, 0}};
  if (::poll(p, 2, ms) <= 0) return {false, false};
  return {(p[0].revents & POLLIN) != 0, (p[1].revents & POLLIN) != 0};
}

/// The address of this machine's interface that routes to `server` (a connected UDP socket's
/// own address; nothing is sent), INADDR_ANY when there is no route.
std::uint32_t interface_towards(const sockaddr_in& server) {
  const int fd = ::socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  sockaddr_in local{};
  socklen_t len = sizeof local;
  const bool ok = fd >= 0 &&
                  ::connect(fd, reinterpret_cast<const sockaddr*>(&server), sizeof server) == 0 &&
                  ::getsockname(fd, reinterpret_cast<sockaddr*>(&local), &len) == 0;
  if (fd >= 0) ::close(fd);
  return ok ? local.sin_addr.s_addr : htonl(INADDR_ANY);
}

std::string ip_text(std::uint32_t ip) {
  char b[INET_ADDRSTRLEN] = {};
  in_addr a{};
  a.s_addr = ip;
  ::inet_ntop(AF_INET, &a, b, sizeof b);
  return b;
}

std::string version_of(const natnet::ServerInfo& i) {
  return std::to_string(i.natnet_version[0]) + "." + std::to_string(i.natnet_version[1]);
}

/// NatNet 3.x over UDP: a command socket (to the server's command port; unicast frames come
/// back on it) and a data socket (the data port, multicast or unicast), bound once.
class NatNetSystem final : public CaptureSystem {
 public:
  /// Binds the sockets on `cfg.bind`, else on the interface that routes to the server where its
  /// name resolves now (loopback for a server on this machine), else on every interface; a
  /// multicast data socket takes the group's port on every address, as the group's datagrams
  /// need, and joins on that interface. Either way only datagrams from the server's address are
  /// read.
  explicit NatNetSystem(const NatNetBridgeConfig& cfg)
      : cfg_(cfg), where_(cfg.server + ":" + std::to_string(cfg.command_port)) {
    std::uint32_t local = htonl(INADDR_ANY);
    if (!cfg.bind.empty()) {
      if (::inet_pton(AF_INET, cfg.bind.c_str(), &local) != 1)
        throw std::runtime_error("bridge: --bind " + cfg.bind + " is not an IPv4 address");
    } else {
      std::string why;
      if (const auto server = resolve(cfg.server, cfg.command_port, why))
        local = interface_towards(*server);
    }
    try {
      command_.bind_port(local, 0, false);
      data_.bind_port(cfg.multicast.empty() ? local : htonl(INADDR_ANY), cfg.data_port,
                      !cfg.multicast.empty());
    } catch (const std::runtime_error& e) {
      throw std::runtime_error(std::string(e.what()) + " on " + ip_text(local) +
                               (cfg.bind.empty() ? "" : " (--bind: an address of this machine?)"));
    }
    if (!cfg.multicast.empty())
      data_.join(cfg.multicast, cfg.bind.empty() ? htonl(INADDR_ANY) : local);
    bound_ = ip_text(local);
  }
  /// The address the sockets are bound on ("0.0.0.0": every one).
  [[nodiscard]] const std::string& bound() const noexcept { return bound_; }
  [[nodiscard]] std::string where() const override { return "NatNet server at " + where_; }

  std::optional<Definitions> open(const std::atomic<bool>& stop, std::string& why) override {
    server_ = resolve(cfg_.server, cfg_.command_port, why);
    if (!server_) return std::nullopt;
    std::vector<natnet::SkeletonDef> defs;
    if (!describe(stop, defs, why)) {
      if (why.empty()) why = "no answer";
      return std::nullopt;
    }
    Definitions d;
    by_id_.clear();
    for (auto& s : defs) {
      by_id_[s.id] = d.skeletons.size();
      d.skeletons.push_back({std::move(s.name), std::move(s.bones)});
    }
    d.rate_hz = cfg_.rate_hz;
    d.axes = AxisConversion{1.0, false};
    d.source = "natnet " + where_;
    d.summary = info_->name + " at " + where_ + " (NatNet " + version_of(*info_) +
                "): " + std::to_string(d.skeletons.size()) + " skeletons";
    first_t_ = NAN;
    rate_checked_ = false;
    return d;
  }

  bool read(Sender& out, const std::function<void(const SystemFrame&)>& on_frame,
            std::string& why) override {
    const auto [c_ready, d_ready] = wait(command_, data_, 100);
    for (Udp* s : {&data_, &command_}) {
      if ((s == &data_ && !d_ready) || (s == &command_ && !c_ready)) continue;
      sockaddr_in from{};
      while (auto d = s->receive(from)) {
        if (!from_server(from, out)) continue;
        if (!datagram(*d, out, on_frame, why)) return false;
      }
    }
    return true;
  }

 private:
  /// The server's info (its NatNet version), then its descriptions, asked for every 500 ms for
  /// up to 5 s. False with `why` (possibly empty: no answer).
  bool describe(const std::atomic<bool>& stop, std::vector<natnet::SkeletonDef>& defs,
                std::string& why) {
    info_.reset();
    auto next_ask = steady::now();
    const auto give_up = steady::now() + std::chrono::seconds(5);
    while (!stop.load() && steady::now() < give_up) {
      if (steady::now() >= next_ask) {
        command_.send_to(*server_, info_ ? natnet::encode(natnet::Message::request_model_def, "")
                                         : natnet::encode_connect());
        next_ask = steady::now() + std::chrono::milliseconds(500);
      }
      if (!wait(command_, command_, 100).first) continue;
      sockaddr_in from{};
      while (auto d = command_.receive(from)) {
        if (from.sin_addr.s_addr != server_->sin_addr.s_addr || from.sin_port != server_->sin_port)
          continue;  // not the server's command socket (counted once streaming)
        std::string bad;
        const auto m = natnet::split(*d, bad);
        if (!m) continue;
        if (m->id == natnet::Message::server_info) {
          info_ = natnet::parse_server_info(m->payload, why);
          if (info_ && !natnet::supported(info_->version())) {
            why = info_->name + " speaks NatNet " + version_of(*info_) +
                  "; this bridge reads NatNet 3.x (Motive 2.x)";
            info_.reset();
          }
          next_ask = steady::now();  // the descriptions next
        } else if (m->id == natnet::Message::model_def && info_) {
          try {
            defs = natnet::parse_model_def(m->payload, info_->version());
            if (defs.empty()) why = "the server describes no skeleton";
          } catch (const std::exception& e) {
            why = e.what();
          }
          if (!defs.empty()) return true;  // (frames after it stay in the socket)
        }
      }
    }
    return false;
  }

  /// One datagram: frames go to `on_frame`; false (with `why`) on a skeleton not described.
  bool datagram(std::string_view bytes, Sender& out,
                const std::function<void(const SystemFrame&)>& on_frame, std::string& why) {
    const std::uint64_t arrived = stream::now_ns();
    std::string bad;
    const auto m = natnet::split(bytes, bad);
    if (!m) {
      ++out.counters().bad_packets;
      out.warn_once("bad datagram", "bridge: a NatNet datagram was dropped: " + bad);
      return true;
    }
    if (m->id != natnet::Message::frame_of_data) return true;
    if (const auto r = natnet::parse_frame(m->payload, info_->version(), frame_); !r) {
      ++out.counters().bad_packets;
      out.warn_once("bad frame", "bridge: a NatNet frame was dropped: " + r.error());
      return true;
    }
    ++out.counters().packets;
    if (info_->clock_hz > 0 && frame_.transmit >= frame_.mid_exposure && frame_.mid_exposure > 0)
      out.system_latency((frame_.transmit - frame_.mid_exposure) * 1000000 / info_->clock_hz);
    check_rate();
    sample_.number = frame_.frame_number;
    sample_.system_ns.reset();
    if (std::isfinite(frame_.timestamp_s))
      sample_.system_ns = std::int64_t(frame_.timestamp_s * 1e9);
    sample_.arrived_ns = arrived;
    sample_.skeletons.clear();
    for (const auto& sk : frame_.skeletons) {
      const auto it = by_id_.find(sk.id);
      if (it == by_id_.end()) {
        why = "skeleton id " + std::to_string(sk.id) +
              " is not described: reading the descriptions again";
        return false;
      }
      sample_.skeletons.push_back({it->second, sk.bones});
    }
    on_frame(sample_);
    return true;
  }

  /// Whether a datagram came from the server: its address, and its command port or the data
  /// port its server info gave (any port where it gave none). Others are counted and dropped (a
  /// foreign frame would start a new session, or feed a stream).
  bool from_server(const sockaddr_in& from, Sender& out) {
    const std::uint16_t port = ntohs(from.sin_port);
    if (from.sin_addr.s_addr == server_->sin_addr.s_addr &&
        (port == cfg_.command_port || info_->data_port == 0 || port == info_->data_port))
      return true;
    ++out.counters().bad_packets;
    out.warn_once("foreign datagram", "bridge: a datagram from " + ip_text(from.sin_addr.s_addr) +
                                          ":" + std::to_string(port) + ", not the server " +
                                          where_ + ", was dropped");
    return false;
  }

  /// NatNet 3 does not say its rate; the timestamps over 100 frames do.
  void check_rate() {
    if (rate_checked_ || !std::isfinite(frame_.timestamp_s)) return;
    if (std::isnan(first_t_)) {
      first_t_ = frame_.timestamp_s;
      first_number_ = frame_.frame_number;
      return;
    }
    if (frame_.frame_number < first_number_ + 100) return;
    const double rate =
        double(frame_.frame_number - first_number_) / (frame_.timestamp_s - first_t_);
    if (std::abs(rate - cfg_.rate_hz) > 0.01 * cfg_.rate_hz)
      log(LogLevel::warn, "bridge: " + where_ + " streams at " + std::to_string(rate) +
                              " Hz, not the --rate-hz " + std::to_string(cfg_.rate_hz) +
                              ": every stream's filters assume the wrong rate; run the bridge "
                              "with --rate-hz " +
                              std::to_string(std::lround(rate)));
    rate_checked_ = true;
  }

  NatNetBridgeConfig cfg_;
  std::string where_, bound_;
  Udp command_, data_;
  std::optional<sockaddr_in> server_;
  std::optional<natnet::ServerInfo> info_;
  std::unordered_map<std::int32_t, std::size_t> by_id_;  // skeleton id -> definition index
  natnet::Frame frame_;
  SystemFrame sample_;
  double first_t_ = NAN;
  std::uint32_t first_number_ = 0;
  bool rate_checked_ = false;
};

}  // namespace

void run_natnet_bridge(const NatNetBridgeConfig& cfg, stream::Sink& sink,
                       const std::atomic<bool>& stop,
                       const std::function<void(const BridgeCounters&)>& status) {
  NatNetSystem system(cfg);
  log(LogLevel::info, "bridge: NatNet sockets bound on " + system.bound());
  run_bridge(system, {cfg.id_prefix, cfg.body_height_m, cfg.status_interval_s}, sink, stop, status);
}

}  // namespace kinespec::bridge
