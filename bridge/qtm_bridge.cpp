#include "qtm_bridge.hpp"

#include <netdb.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cctype>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <optional>
#include <thread>

#include "qtm.hpp"
#include "stream/log.hpp"
#include "stream/wire.hpp"

namespace kinespec::bridge {

namespace {

using steady = std::chrono::steady_clock;
using stream::log;
using stream::LogLevel;
constexpr auto kAnswerTimeout = std::chrono::seconds(5);

/// A TCP connection to QTM (RAII).
class Connection {
 public:
  Connection() = default;
  Connection(const Connection&) = delete;
  Connection& operator=(const Connection&) = delete;
  ~Connection() {
    if (fd_ >= 0) ::close(fd_);
  }

  /// Connects within 2 s; `why` says what failed.
  bool open(const std::string& host, std::uint16_t port, std::string& why) {
    addrinfo hints{};
    hints.ai_socktype = SOCK_STREAM;
    addrinfo* res = nullptr;
    if (const int e = ::getaddrinfo(host.c_str(), std::to_string(port).c_str(), &hints, &res)) {
      why = "cannot resolve " + host + ": " + gai_strerror(e);
      return false;
    }
    for (addrinfo* a = res; a; a = a->ai_next) {
      fd_ = ::socket(a->ai_family, a->ai_socktype | SOCK_NONBLOCK | SOCK_CLOEXEC, a->ai_protocol);
      if (fd_ < 0) continue;
      if (::connect(fd_, a->ai_addr, a->ai_addrlen) == 0 || errno == EINPROGRESS) {
        pollfd p{fd_, POLLOUT, 0};
        int err = 0;
        socklen_t len = sizeof err;
        if (::poll(&p, 1, 2000) == 1 && ::getsockopt(fd_, SOL_SOCKET, SO_ERROR, &err, &len) == 0 &&
            err == 0) {
          const int one = 1;  // the RT protocol's advice: frames go out at once
          ::setsockopt(fd_, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
          ::freeaddrinfo(res);
          return true;
        }
        why = err ? std::strerror(err) : "no answer within 2 s";
      } else {
        why = std::strerror(errno);
      }
      ::close(fd_);
      fd_ = -1;
    }
    ::freeaddrinfo(res);
    return false;
  }

  bool send_all(std::string_view b) {
    while (!b.empty()) {
      const ssize_t n = ::send(fd_, b.data(), b.size(), MSG_NOSIGNAL);
      if (n < 0 && errno == EAGAIN) {
        pollfd p{fd_, POLLOUT, 0};
        if (::poll(&p, 1, 2000) != 1) return false;
        continue;
      }
      if (n <= 0) return false;
      b.remove_prefix(std::size_t(n));
    }
    return true;
  }

  /// Waits up to timeout_ms for bytes and appends them to `reader`. Returns false when the
  /// connection is closed or failed (`why` says which).
  bool read_some(qtm::PacketReader& reader, int timeout_ms, std::string& why) {
    pollfd p{fd_, POLLIN, 0};
    const int r = ::poll(&p, 1, timeout_ms);
    if (r == 0) return true;
    if (r < 0) return errno == EINTR;
    char buf[65536];
    const ssize_t n = ::recv(fd_, buf, sizeof buf, 0);
    if (n == 0) {
      why = "QTM closed the connection";
      return false;
    }
    if (n < 0) {
      if (errno == EAGAIN || errno == EINTR) return true;
      why = std::strerror(errno);
      return false;
    }
    reader.append(std::string_view(buf, std::size_t(n)));
    return true;
  }

 private:
  int fd_ = -1;
};

/// The first packet of one of `types` (events in between are logged), within kAnswerTimeout.
std::optional<qtm::Packet> await(Connection& c, qtm::PacketReader& reader,
                                 std::initializer_list<qtm::PacketType> types,
                                 const std::atomic<bool>& stop, std::string& why) {
  const auto until = steady::now() + kAnswerTimeout;
  while (!stop.load() && steady::now() < until) {
    while (auto p = reader.next()) {
      for (auto t : types)
        if (p->type == t) return p;
      if (p->type == qtm::PacketType::error) {
        why = "QTM: " + std::string(p->text());
        return std::nullopt;
      }
    }
    if (!reader.broken().empty()) {
      why = reader.broken();
      return std::nullopt;
    }
    if (!c.read_some(reader, 100, why)) return std::nullopt;
  }
  if (why.empty()) why = "no answer from QTM within 5 s";
  return std::nullopt;
}

/// <Frequency>N</Frequency> of the General parameters.
double frequency_of(std::string_view xml) {
  const auto a = xml.find("<Frequency>");
  if (a == std::string_view::npos) return 0;
  const auto b = xml.find("</Frequency>", a);
  if (b == std::string_view::npos) return 0;
  try {
    return std::stod(std::string(xml.substr(a + 11, b - a - 11)));
  } catch (const std::exception&) {
    return 0;
  }
}

}  // namespace

void run_qtm_bridge(const QtmBridgeConfig& cfg, stream::Sink& sink, const std::atomic<bool>& stop,
                    const std::function<void(const BridgeCounters&)>& status) {
  Sender out(sink, cfg.status_interval_s, status);
  BridgeCounters& counters = out.counters();
  auto pause = [&] { out.pause(stop); };
  const std::string where = cfg.host + ":" + std::to_string(cfg.port);
  bool reported_outage = false;
  qtm::DataFrame data;
  while (!stop.load()) {
    Connection c;
    std::string why;
    if (!c.open(cfg.host, cfg.port, why)) {
      if (!reported_outage)
        log(LogLevel::warn,
            "bridge: cannot reach QTM at " + where + " (" + why + "); trying again every second");
      reported_outage = true;
      pause();
      continue;
    }
    qtm::PacketReader reader;
    // The welcome, the version, the rate and the skeletons, in this order.
    std::optional<qtm::Packet> p = await(c, reader, {qtm::PacketType::command}, stop, why);
    std::string xml_general, xml_skeletons;
    if (p && c.send_all(qtm::encode_command(std::string("Version ") + qtm::kProtocolVersion)))
      p = await(c, reader, {qtm::PacketType::command}, stop, why);
    if (p && c.send_all(qtm::encode_command("GetParameters General")))
      if ((p = await(c, reader, {qtm::PacketType::xml}, stop, why))) xml_general = p->text();
    // World coordinates where the server knows `:global` (the `Skeleton` component alone is
    // each segment relative to its parent); a server that refuses it streams local data, which
    // the skeleton streams compose.
    bool local = false;
    if (p && c.send_all(qtm::encode_command("GetParameters Skeleton:global"))) {
      p = await(c, reader, {qtm::PacketType::xml, qtm::PacketType::error}, stop, why);
      if (p && p->type == qtm::PacketType::error) {
        log(LogLevel::info, "bridge: QTM at " + where + " does not know Skeleton:global (" +
                                std::string(p->text()) +
                                "): streaming Skeleton (local) and composing world positions");
        local = true;
        if (c.send_all(qtm::encode_command("GetParameters Skeleton")))
          p = await(c, reader, {qtm::PacketType::xml}, stop, why);
      }
      if (p) xml_skeletons = p->text();
    }
    if (!p) {
      if (!stop.load()) log(LogLevel::warn, "bridge: QTM at " + where + ": " + why);
      pause();
      continue;
    }
    const double rate = frequency_of(xml_general);
    std::vector<Performer> performers;
    try {
      if (!(rate > 0 && rate <= 10000))
        throw std::runtime_error("the General parameters give no frame rate in (0, 10000] Hz");
      const std::uint32_t session = random_session();
      for (const auto& def : qtm::parse_skeleton_parameters(xml_skeletons)) {
        performers.push_back({SkeletonStream(stream_id_of(cfg.id_prefix, def.name), session, rate,
                                             "qtm " + where + " skeleton " + def.name, def.segments,
                                             AxisConversion{0.001, true})});
        if (cfg.body_height_m > 0) performers.back().stream.set_body_height(cfg.body_height_m);
        performers.back().stream.set_local(local);
      }
    } catch (const std::exception& e) {
      log(LogLevel::warn, "bridge: QTM at " + where + ": " + e.what());
      pause();
      continue;
    }
    if (!c.send_all(qtm::encode_command(local ? "StreamFrames AllFrames Skeleton"
                                              : "StreamFrames AllFrames Skeleton:global"))) {
      pause();
      continue;
    }
    ++counters.connections;
    counters.skeletons = std::uint32_t(performers.size());
    reported_outage = false;
    log(LogLevel::info, "bridge: QTM at " + where + ": " + std::to_string(performers.size()) +
                            " skeletons at " + std::to_string(rate) + " Hz, streaming");
    CaptureClock clock;
    std::int64_t last_frame = -1;
    bool again = false;  // the definitions changed: connect again
    while (!stop.load() && !again) {
      if (!c.read_some(reader, 100, why)) {
        log(LogLevel::warn, "bridge: " + why + " (" + where + "); connecting again");
        break;
      }
      const std::uint64_t arrived = stream::now_ns();
      while (auto pk = reader.next()) {
        if (pk->type == qtm::PacketType::event) {
          if (!pk->payload.empty())
            log(LogLevel::info, "bridge: QTM event " + std::to_string(int(pk->payload[0])));
          continue;
        }
        if (pk->type == qtm::PacketType::error) {
          out.warn_once("qtm error", "bridge: QTM: " + std::string(pk->text()));
          continue;
        }
        if (pk->type != qtm::PacketType::data) continue;
        if (const auto bad = qtm::parse_data(pk->payload, data)) {
          ++counters.bad_packets;
          out.warn_once("bad packet", "bridge: a QTM data packet was dropped: " + *bad);
          continue;
        }
        ++counters.packets;
        if (!data.has_skeletons) continue;
        if (data.skeletons.size() != performers.size()) {
          log(LogLevel::info, "bridge: QTM streams " + std::to_string(data.skeletons.size()) +
                                  " skeletons, " + std::to_string(performers.size()) +
                                  " were defined: reading the definitions again");
          again = true;
          break;
        }
        if (std::int64_t(data.frame_number) < last_frame) {
          // A new measurement (QTM restarted it): a new session, every description again.
          const std::uint32_t session = random_session();
          for (auto& pf : performers) {
            pf.stream.set_session(session);
            pf.described = false;
          }
          clock.reset();
        }
        last_frame = data.frame_number;
        const std::uint64_t capture_ns =
            clock.local(std::int64_t(data.timestamp_us * 1000), arrived);
        for (std::size_t i = 0; i < performers.size(); ++i)
          if (!data.skeletons[i].empty())  // (empty: not tracked this frame)
            out.send(performers[i], data.skeletons[i], data.frame_number, capture_ns, arrived);
      }
      if (!reader.broken().empty()) {
        ++counters.framing_lost;
        log(LogLevel::warn, "bridge: " + reader.broken() + " (" + where + "); connecting again");
        break;
      }
      out.report();
    }
    if (!stop.load() && !again) pause();
  }
  out.report(true);
}

}  // namespace kinespec::bridge
