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
#include <memory>
#include <optional>
#include <thread>

#include "bridge_loop.hpp"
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

/// QTM's RT protocol over one TCP connection at a time.
class QtmSystem final : public CaptureSystem {
 public:
  explicit QtmSystem(const QtmBridgeConfig& cfg)
      : cfg_(cfg), where_(cfg.host + ":" + std::to_string(cfg.port)) {}
  [[nodiscard]] std::string where() const override { return "QTM at " + where_; }

  std::optional<Definitions> open(const std::atomic<bool>& stop, std::string& why) override {
    c_ = std::make_unique<Connection>();
    reader_ = qtm::PacketReader();
    if (!c_->open(cfg_.host, cfg_.port, why)) {
      why = "cannot reach it (" + why + ")";
      return std::nullopt;
    }
    // The welcome, the version, the rate and the skeletons, in this order.
    std::optional<qtm::Packet> p = await(*c_, reader_, {qtm::PacketType::command}, stop, why);
    if (p && c_->send_all(qtm::encode_command(std::string("Version ") + qtm::kProtocolVersion)))
      p = await(*c_, reader_, {qtm::PacketType::command}, stop, why);
    std::string general;
    if (p && c_->send_all(qtm::encode_command("GetParameters General")))
      if ((p = await(*c_, reader_, {qtm::PacketType::xml}, stop, why))) general = p->text();
    Definitions d;
    const auto xml = p ? skeleton_parameters(stop, d.local, why) : std::nullopt;
    if (!xml) return std::nullopt;
    d.rate_hz = frequency_of(general);
    d.axes = AxisConversion{0.001, true};
    d.source = "qtm " + where_;
    try {
      if (!(d.rate_hz > 0 && d.rate_hz <= 10000))
        throw std::runtime_error("the General parameters give no frame rate in (0, 10000] Hz");
      for (auto& def : qtm::parse_skeleton_parameters(*xml))
        d.skeletons.push_back({std::move(def.name), std::move(def.segments)});
    } catch (const std::exception& e) {
      why = e.what();
      return std::nullopt;
    }
    if (!c_->send_all(qtm::encode_command(d.local ? "StreamFrames AllFrames Skeleton"
                                                  : "StreamFrames AllFrames Skeleton:global"))) {
      why = "the connection failed";
      return std::nullopt;
    }
    skeletons_ = d.skeletons.size();
    d.summary = where() + ": " + std::to_string(skeletons_) + " skeletons at " +
                std::to_string(d.rate_hz) + " Hz";
    return d;
  }

  bool read(Sender& out, const std::function<void(const SystemFrame&)>& on_frame,
            std::string& why) override {
    if (!c_->read_some(reader_, 100, why)) return false;
    const std::uint64_t arrived = stream::now_ns();
    while (auto pk = reader_.next()) {
      if (pk->type == qtm::PacketType::event) {
        if (!pk->payload.empty())
          log(LogLevel::info, "bridge: QTM event " + std::to_string(int(pk->payload[0])));
      } else if (pk->type == qtm::PacketType::error) {
        out.warn_once("qtm error", "bridge: QTM: " + std::string(pk->text()));
      } else if (pk->type == qtm::PacketType::data && !frame(*pk, arrived, out, on_frame, why)) {
        return false;
      }
    }
    if (!reader_.broken().empty()) {
      ++out.counters().framing_lost;
      why = reader_.broken();
      return false;
    }
    return true;
  }

 private:
  /// The skeleton parameters: `Skeleton:global` where QTM knows it, else `Skeleton` (local:
  /// each segment relative to its parent, which the streams compose).
  std::optional<std::string> skeleton_parameters(const std::atomic<bool>& stop, bool& local,
                                                 std::string& why) {
    local = false;
    if (!c_->send_all(qtm::encode_command("GetParameters Skeleton:global"))) return std::nullopt;
    auto p = await(*c_, reader_, {qtm::PacketType::xml, qtm::PacketType::error}, stop, why);
    if (p && p->type == qtm::PacketType::error) {
      log(LogLevel::info, "bridge: " + where() + " does not know Skeleton:global (" +
                              std::string(p->text()) +
                              "): streaming Skeleton (local) and composing world positions");
      local = true;
      if (!c_->send_all(qtm::encode_command("GetParameters Skeleton"))) return std::nullopt;
      p = await(*c_, reader_, {qtm::PacketType::xml}, stop, why);
    }
    if (!p) return std::nullopt;
    return std::string(p->text());
  }

  /// One data packet: false (with `why`) when its skeletons are not the defined ones.
  bool frame(const qtm::Packet& pk, std::uint64_t arrived, Sender& out,
             const std::function<void(const SystemFrame&)>& on_frame, std::string& why) {
    if (const auto r = qtm::parse_data(pk.payload, data_); !r) {
      ++out.counters().bad_packets;
      out.warn_once("bad packet", "bridge: a QTM data packet was dropped: " + r.error());
      return true;
    }
    ++out.counters().packets;
    if (!data_.has_skeletons) return true;
    if (data_.skeletons.size() != skeletons_) {
      why = "QTM streams " + std::to_string(data_.skeletons.size()) + " skeletons, " +
            std::to_string(skeletons_) + " were defined: reading the definitions again";
      return false;
    }
    frame_.number = data_.frame_number;
    frame_.system_ns = std::int64_t(data_.timestamp_us * 1000);
    frame_.arrived_ns = arrived;
    frame_.skeletons.resize(skeletons_);
    for (std::size_t i = 0; i < skeletons_; ++i) frame_.skeletons[i] = {i, data_.skeletons[i]};
    on_frame(frame_);
    return true;
  }

  QtmBridgeConfig cfg_;
  std::string where_;
  std::unique_ptr<Connection> c_;
  qtm::PacketReader reader_;
  qtm::DataFrame data_;
  SystemFrame frame_;
  std::size_t skeletons_ = 0;
};

}  // namespace

void run_qtm_bridge(const QtmBridgeConfig& cfg, stream::Sink& sink, const std::atomic<bool>& stop,
                    const std::function<void(const BridgeCounters&)>& status) {
  QtmSystem system(cfg);
  run_bridge(system, {cfg.id_prefix, cfg.body_height_m, cfg.status_interval_s}, sink, stop, status);
}

}  // namespace kinespec::bridge
