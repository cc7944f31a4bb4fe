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

#include "natnet.hpp"
#include "stream/log.hpp"
#include "stream/wire.hpp"

namespace kinespec::bridge {

namespace {

using steady = std::chrono::steady_clock;
using stream::log;
using stream::LogLevel;
constexpr auto kSilence = std::chrono::seconds(3);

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

  void bind_port(std::uint16_t port, bool shared) {
    const int one = 1;
    if (shared) ::setsockopt(fd_, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);  // multicast
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_ANY);
    a.sin_port = htons(port);
    if (::bind(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0)
      throw std::runtime_error("bridge: cannot bind UDP port " + std::to_string(port) + ": " +
                               std::strerror(errno));
  }
  void join(const std::string& group) {
    ip_mreq m{};
    if (::inet_pton(AF_INET, group.c_str(), &m.imr_multiaddr) != 1)
      throw std::runtime_error("bridge: --multicast " + group + " is not an IPv4 address");
    m.imr_interface.s_addr = htonl(INADDR_ANY);
    if (::setsockopt(fd_, IPPROTO_IP, IP_ADD_MEMBERSHIP, &m, sizeof m) != 0)
      throw std::runtime_error("bridge: cannot join " + group + ": " + std::strerror(errno));
  }
  void send_to(const sockaddr_in& to, std::string_view b) {
    (void)::sendto(fd_, b.data(), b.size(), 0, reinterpret_cast<const sockaddr*>(&to), sizeof to);
  }
  /// One datagram if there is one (non-blocking), else empty.
  std::optional<std::string_view> receive() {
    const ssize_t n = ::recv(fd_, buf_, sizeof buf_, MSG_DONTWAIT);
    if (n < 0) return std::nullopt;
    return std::string_view(buf_, std::size_t(n));
  }

 private:
  int fd_;
  char buf_[65536];
};

sockaddr_in resolve(const std::string& host, std::uint16_t port) {
  addrinfo hints{};
  hints.ai_family = AF_INET;
  hints.ai_socktype = SOCK_DGRAM;
  addrinfo* res = nullptr;
  if (const int e = ::getaddrinfo(host.c_str(), nullptr, &hints, &res))
    throw std::runtime_error("bridge: cannot resolve " + host + ": " + gai_strerror(e));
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

}  // namespace

void run_natnet_bridge(const NatNetBridgeConfig& cfg, stream::Sink& sink,
                       const std::atomic<bool>& stop,
                       const std::function<void(const BridgeCounters&)>& status) {
  Sender out(sink, cfg.status_interval_s, status);
  BridgeCounters& counters = out.counters();
  const sockaddr_in server = resolve(cfg.server, cfg.command_port);
  const std::string where = cfg.server + ":" + std::to_string(cfg.command_port);
  Udp command, data;
  command.bind_port(0, false);
  data.bind_port(cfg.data_port, !cfg.multicast.empty());
  if (!cfg.multicast.empty()) data.join(cfg.multicast);
  natnet::Frame frame;
  bool reported_outage = false;
  while (!stop.load()) {
    // 1. The server's info (its NatNet version), asked for every second.
    std::optional<natnet::ServerInfo> info;
    std::vector<natnet::SkeletonDef> defs;
    std::string why;
    auto next_ask = steady::now();
    const auto give_up = steady::now() + std::chrono::seconds(5);
    while (!stop.load() && (!info || defs.empty()) && steady::now() < give_up) {
      if (steady::now() >= next_ask) {
        command.send_to(server, info ? natnet::encode(natnet::Message::request_model_def, "")
                                     : natnet::encode_connect());
        next_ask = steady::now() + std::chrono::milliseconds(500);
      }
      out.report();
      if (!wait(command, command, 100).first) continue;
      while (auto d = command.receive()) {
        const auto m = natnet::split(*d, why);
        if (!m) continue;
        if (m->id == natnet::Message::server_info) {
          info = natnet::parse_server_info(m->payload, why);
          if (info && !natnet::supported(info->version())) {
            log(LogLevel::error, "bridge: " + info->name + " at " + where + " speaks NatNet " +
                                     std::to_string(info->natnet_version[0]) + "." +
                                     std::to_string(info->natnet_version[1]) +
                                     "; this bridge reads NatNet 3.x (Motive 2.x)");
            info.reset();
          }
          next_ask = steady::now();  // the descriptions next
        } else if (m->id == natnet::Message::model_def && info) {
          try {
            defs = natnet::parse_model_def(m->payload, info->version());
            if (defs.empty()) why = "the server describes no skeleton";
          } catch (const std::exception& e) {
            why = e.what();
          }
          if (!defs.empty()) break;  // (frames after it stay in the socket for the session)
        }
      }
    }
    if (stop.load()) break;
    if (!info || defs.empty()) {
      if (!reported_outage)
        log(LogLevel::warn, "bridge: no NatNet server answers at " + where +
                                (why.empty() ? "" : " (" + why + ")") +
                                "; trying again every second");
      reported_outage = true;
      out.pause(stop);
      continue;
    }
    reported_outage = false;
    // 2. The skeletons of this session.
    const std::uint32_t session = random_session();
    std::vector<Performer> performers;
    std::unordered_map<std::int32_t, std::size_t> by_id;
    try {
      for (const auto& d : defs) {
        by_id[d.id] = performers.size();
        performers.push_back({SkeletonStream(stream_id_of(cfg.id_prefix, d.name), session,
                                             cfg.rate_hz, "natnet " + where + " skeleton " + d.name,
                                             d.bones, AxisConversion{1.0, false})});
        if (cfg.body_height_m > 0) performers.back().stream.set_body_height(cfg.body_height_m);
      }
    } catch (const std::exception& e) {
      log(LogLevel::warn, std::string("bridge: ") + e.what());
      out.pause(stop);
      continue;
    }
    ++counters.connections;
    counters.skeletons = std::uint32_t(performers.size());
    log(LogLevel::info, "bridge: " + info->name + " at " + where + " (NatNet " +
                            std::to_string(info->natnet_version[0]) + "." +
                            std::to_string(info->natnet_version[1]) +
                            "): " + std::to_string(performers.size()) + " skeletons, streaming");
    // 3. Frames, from the data socket (multicast or unicast) and the command socket (unicast).
    auto last_heard = steady::now();
    std::int64_t last_frame = -1;
    CaptureClock clock;
    double first_t = NAN;
    std::uint32_t first_number = 0;
    bool rate_checked = false;
    bool again = false;
    while (!stop.load() && !again) {
      const auto [c_ready, d_ready] = wait(command, data, 100);
      for (Udp* s : {&data, &command}) {
        if ((s == &data && !d_ready) || (s == &command && !c_ready)) continue;
        while (auto d = s->receive()) {
          const std::uint64_t arrived = stream::now_ns();
          const auto m = natnet::split(*d, why);
          if (!m) {
            ++counters.bad_packets;
            out.warn_once("bad datagram", "bridge: a NatNet datagram was dropped: " + why);
            continue;
          }
          if (m->id != natnet::Message::frame_of_data) continue;
          if (const auto bad = natnet::parse_frame(m->payload, info->version(), frame)) {
            ++counters.bad_packets;
            out.warn_once("bad frame", "bridge: a NatNet frame was dropped: " + *bad);
            continue;
          }
          ++counters.packets;
          last_heard = steady::now();
          if (info->clock_hz > 0 && frame.transmit >= frame.mid_exposure && frame.mid_exposure > 0)
            out.system_latency((frame.transmit - frame.mid_exposure) * 1000000 / info->clock_hz);
          if (std::int64_t(frame.frame_number) < last_frame) {
            log(LogLevel::info,
                "bridge: NatNet frame numbers went back (Motive restarted?): "
                "a new session");
            again = true;
            break;
          }
          last_frame = frame.frame_number;
          std::uint64_t capture_ns = arrived;
          if (std::isfinite(frame.timestamp_s)) {
            if (std::isnan(first_t)) {
              first_t = frame.timestamp_s;
              first_number = frame.frame_number;
            }
            capture_ns = clock.local(std::int64_t(frame.timestamp_s * 1e9), arrived);
            // NatNet 3 does not say its rate; the timestamps over 100 frames do.
            if (!rate_checked && frame.frame_number >= first_number + 100) {
              const double rate =
                  double(frame.frame_number - first_number) / (frame.timestamp_s - first_t);
              if (std::abs(rate - cfg.rate_hz) > 0.01 * cfg.rate_hz)
                log(LogLevel::warn, "bridge: " + where + " streams at " + std::to_string(rate) +
                                        " Hz, not the --rate-hz " + std::to_string(cfg.rate_hz) +
                                        ": every stream's filters assume the wrong rate; run "
                                        "the bridge with --rate-hz " +
                                        std::to_string(std::lround(rate)));
              rate_checked = true;
            }
          }
          for (const auto& sk : frame.skeletons) {
            const auto it = by_id.find(sk.id);
            if (it == by_id.end()) {
              log(LogLevel::info, "bridge: skeleton id " + std::to_string(sk.id) +
                                      " is not described: reading the descriptions again");
              again = true;
              break;
            }
            if (!sk.bones.empty())
              out.send(performers[it->second], sk.bones, frame.frame_number, capture_ns, arrived);
          }
          if (again) break;
        }
        if (again) break;
      }
      if (steady::now() - last_heard > kSilence) {
        log(LogLevel::warn, "bridge: no frame from " + where + " for 3 s; connecting again");
        break;
      }
      out.report();
    }
  }
  out.report(true);
}

}  // namespace kinespec::bridge
