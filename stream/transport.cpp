#include "transport.hpp"

#include <arpa/inet.h>
#include <dirent.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <boost/asio/ip/address.hpp>
#include <boost/asio/ip/udp.hpp>
#include <boost/system/error_code.hpp>
#include <cerrno>
#include <cstring>
#include <fstream>
#include <regex>
#include <sstream>
#include <stdexcept>

#include "wire.hpp"

namespace kinespec::stream {

namespace asio = boost::asio;
using asio::ip::udp;

HostPort parse_host_port(const std::string& hp) {
  const auto colon = hp.rfind(':');
  if (colon == std::string::npos || colon == 0 || colon + 1 >= hp.size())
    throw std::invalid_argument("'" + hp + "' is not HOST:PORT");
  std::string host = hp.substr(0, colon);
  if (host.size() > 2 && host.front() == '[' && host.back() == ']')
    host = host.substr(1, host.size() - 2);
  const std::string port_s = hp.substr(colon + 1);
  int port = -1;
  try {
    std::size_t used = 0;
    port = std::stoi(port_s, &used);
    if (used != port_s.size()) port = -1;
  } catch (...) {
  }
  if (port < 0 || port > 65535)
    throw std::invalid_argument("'" + hp + "': port '" + port_s + "' is not 0..65535");
  boost::system::error_code ec;
  auto addr = asio::ip::make_address(host == "localhost" ? "127.0.0.1" : host, ec);
  if (ec) {
    asio::io_context io;
    udp::resolver r(io);
    auto res = r.resolve(udp::v4(), host, port_s, ec);
    if (ec || res.empty())
      throw std::invalid_argument("'" + hp + "': cannot resolve host '" + host + "'");
    return {res.begin()->endpoint().address(), static_cast<unsigned short>(port)};
  }
  return {addr, static_cast<unsigned short>(port)};
}

udp::endpoint parse_udp_endpoint(const std::string& hp) {
  const HostPort h = parse_host_port(hp);
  return {h.address, h.port};
}

namespace {
class ZmqPubOutput final : public MessageOutput {
 public:
  ZmqPubOutput(std::unique_ptr<zmq::socket_t> pub, std::string endpoint)
      : pub_(std::move(pub)), endpoint_(std::move(endpoint)) {}
  void send(std::string_view topic, std::string_view body) noexcept override {
    try {
      (void)pub_->send(zmq::buffer(topic), zmq::send_flags::sndmore | zmq::send_flags::dontwait);
      (void)pub_->send(zmq::buffer(body), zmq::send_flags::dontwait);
    } catch (const zmq::error_t&) {  // (the context is terminating)
    }
  }
  std::string describe() const override { return endpoint_; }

 private:
  std::unique_ptr<zmq::socket_t> pub_;
  std::string endpoint_;
};
}  // namespace

namespace {
constexpr std::size_t kZmqMessagesPerRound = 4096;  // per ZeroMQ input and round
constexpr std::size_t kUdpBatch = 64;               // datagrams per recvmmsg
constexpr int kUdpBatchesPerRound = 64;             // recvmmsg calls per UDP input and round

class ZmqInput final : public MessageInput {
 public:
  ZmqInput(std::unique_ptr<zmq::socket_t> s, std::string describe)
      : socket_(std::move(s)), describe_(std::move(describe)) {}
  zmq::pollitem_t poll_item() override { return {socket_->handle(), 0, ZMQ_POLLIN, 0}; }
  void receive(short, const Take& take) override {
    for (std::size_t n = 0;
         n < kZmqMessagesPerRound && socket_->recv(msg_, zmq::recv_flags::dontwait); ++n)
      take(std::string_view(static_cast<const char*>(msg_.data()), msg_.size()), now_ns(), 0);
  }
  std::string describe() const override { return describe_; }

 private:
  std::unique_ptr<zmq::socket_t> socket_;
  std::string describe_;
  zmq::message_t msg_;
};
}  // namespace

std::unique_ptr<MessageInput> make_zmq_input(std::unique_ptr<zmq::socket_t> socket,
                                             std::string describe) {
  return std::make_unique<ZmqInput>(std::move(socket), std::move(describe));
}

zmq::pollitem_t UdpInput::poll_item() {
  return {nullptr, receiver_->native_handle(), ZMQ_POLLIN, 0};
}

void UdpInput::receive(short, const Take& take) {
  for (int n = 0; n < kUdpBatchesPerRound; ++n) {
    const auto& batch = receiver_->receive_batch(kUdpBatch);
    const auto& from = receiver_->batch_sources();
    const auto& arrived = receiver_->batch_times();  // (a batch may have gathered a while)
    for (std::size_t k = 0; k < batch.size(); ++k) take(batch[k], arrived[k], from[k]);
    // A short batch drained the socket: what arrives later wakes the poll (a system call
    // saved per round; they are what costs most on a virtual machine).
    if (batch.size() < kUdpBatch) break;
  }
}

std::string UdpInput::describe() const { return receiver_->describe(); }

std::unique_ptr<MessageOutput> make_zmq_pub_output(std::unique_ptr<zmq::socket_t> pub,
                                                   std::string endpoint) {
  return std::make_unique<ZmqPubOutput>(std::move(pub), std::move(endpoint));
}

std::uint64_t source_key(const sockaddr_storage& a) noexcept {
  if (a.ss_family == AF_INET) {
    const auto& v4 = reinterpret_cast<const sockaddr_in&>(a);
    return (std::uint64_t(1) << 48) | (std::uint64_t(ntohl(v4.sin_addr.s_addr)) << 16) |
           ntohs(v4.sin_port);
  }
  if (a.ss_family == AF_INET6) {
    const auto& v6 = reinterpret_cast<const sockaddr_in6&>(a);
    std::uint64_t h = 1469598103934665603ull;  // FNV-1a over address and port
    for (unsigned char c : v6.sin6_addr.s6_addr) h = (h ^ c) * 1099511628211ull;
    h = (h ^ v6.sin6_port) * 1099511628211ull;
    return h | (std::uint64_t(1) << 63);
  }
  return 2;  // some other family: one key for all of them
}

void check_zmq_endpoint(const std::string& ep) {
  static const std::regex tcp(R"(tcp://(\*|\[[0-9a-fA-F:.]+\]|[A-Za-z0-9_.-]+):[0-9]{1,5})");
  static const std::regex other(R"((ipc|inproc)://.+)");
  if (!std::regex_match(ep, tcp) && !std::regex_match(ep, other))
    throw std::invalid_argument("zmq endpoint '" + ep +
                                "' is not tcp://HOST:PORT (e.g. tcp://127.0.0.1:45455), "
                                "ipc://PATH or inproc://NAME");
}

std::string udp_port_holder(unsigned port) {
  // /proc/net/udp{,6}: "sl local_address rem_address st ... uid timeout inode", ports in hex
  std::vector<std::string> inodes;
  for (const char* table : {"/proc/net/udp", "/proc/net/udp6"}) {
    std::ifstream in(table);
    std::string line;
    std::getline(in, line);
    while (std::getline(in, line)) {
      std::istringstream ls(line);
      std::string sl, local, remote, st, queues, tr, retr, uid, timeout, inode;
      if (!(ls >> sl >> local >> remote >> st >> queues >> tr >> retr >> uid >> timeout >> inode))
        continue;
      const auto colon = local.rfind(':');
      if (colon != std::string::npos && std::stoul(local.substr(colon + 1), nullptr, 16) == port)
        inodes.push_back("socket:[" + inode + "]");
    }
  }
  if (inodes.empty()) return "";
  DIR* proc = ::opendir("/proc");
  if (!proc) return "";
  std::string who;
  while (dirent* e = ::readdir(proc)) {
    const std::string pid = e->d_name;
    if (pid.find_first_not_of("0123456789") != std::string::npos) continue;
    const std::string fd_dir = "/proc/" + pid + "/fd";
    DIR* fds = ::opendir(fd_dir.c_str());
    if (!fds) continue;
    while (dirent* f = ::readdir(fds)) {
      char target[64] = {};
      const std::string link = fd_dir + "/" + f->d_name;
      const auto n = ::readlink(link.c_str(), target, sizeof target - 1);
      if (n <= 0) continue;
      if (std::find(inodes.begin(), inodes.end(), std::string(target, std::size_t(n))) ==
          inodes.end())
        continue;
      std::string comm;
      std::ifstream("/proc/" + pid + "/comm") >> comm;
      who = "process " + pid + " (" + comm + ")";
      break;
    }
    ::closedir(fds);
    if (!who.empty()) break;
  }
  ::closedir(proc);
  return who;
}

namespace {

class UdpSink final : public Sink {
 public:
  UdpSink(const std::string& hp, DatagramKeys keys)
      : to_(parse_udp_endpoint(hp)), socket_(io_), keys_(std::move(keys)) {
    socket_.open(to_.protocol());
    socket_.non_blocking(true);
    socket_.set_option(asio::socket_base::send_buffer_size(4 << 20));
    // Connected, so that the kernel reports "port unreachable" (nothing listens there) to us
    // as a refused send instead of dropping the news.
    socket_.connect(to_);
    text_ = "udp " + hp + (keys_.empty() ? "" : " (signed with key " + keys_.name(0) + ")");
  }
  bool send(std::string_view bytes) override {
    if (!keys_.empty()) {
      signed_.assign(bytes.data(), bytes.size());
      keys_.sign(signed_);
      bytes = signed_;
    }
    boost::system::error_code ec;
    socket_.send(asio::buffer(bytes.data(), bytes.size()), 0, ec);
    return !ec;
  }
  std::string describe() const override { return text_; }

 private:
  asio::io_context io_;
  udp::endpoint to_;
  udp::socket socket_;
  DatagramKeys keys_;
  std::string signed_;
  std::string text_;
};

class ZmqSink final : public Sink {
 public:
  ZmqSink(zmq::context_t& ctx, const std::string& ep, zmq::socket_type type, bool bind,
          const CurveClient& curve = {})
      : socket_(ctx, type) {
    socket_.set(zmq::sockopt::linger, 1000);
    socket_.set(zmq::sockopt::sndhwm, 100000);
    make_curve_client(socket_, curve);
    if (bind) {
      text_ = "zmq " + bind_socket(socket_, ep);
    } else {
      connect_socket(socket_, ep);
      text_ = "zmq " + ep;
    }
  }
  bool send(std::string_view bytes) override {
    auto r = socket_.send(zmq::const_buffer(bytes.data(), bytes.size()), zmq::send_flags::dontwait);
    return r.has_value();
  }
  std::string describe() const override { return text_; }

 private:
  zmq::socket_t socket_;
  std::string text_;
};

}  // namespace

std::unique_ptr<Sink> make_udp_sink(const std::string& hp, DatagramKeys keys) {
  return std::make_unique<UdpSink>(hp, std::move(keys));
}
std::unique_ptr<Sink> make_zmq_push_sink(zmq::context_t& ctx, const std::string& ep,
                                         const CurveClient& curve) {
  return std::make_unique<ZmqSink>(ctx, ep, zmq::socket_type::push, false, curve);
}
std::unique_ptr<Sink> make_zmq_pub_sink(zmq::context_t& ctx, const std::string& ep) {
  return std::make_unique<ZmqSink>(ctx, ep, zmq::socket_type::pub, true);
}

UdpReceiver::UdpReceiver(const std::string& hp, int rcvbuf) : socket_(io_) {
  const udp::endpoint ep = parse_udp_endpoint(hp);
  socket_.open(ep.protocol());
  // No SO_REUSEADDR: on Linux it lets a second unicast socket bind the same port and take the
  // traffic from the first (a second node started by mistake, silently).
  // SO_RCVBUFFORCE may exceed net.core.rmem_max (with the privilege); SO_RCVBUF may not.
  if (::setsockopt(socket_.native_handle(), SOL_SOCKET, SO_RCVBUFFORCE, &rcvbuf, sizeof rcvbuf) !=
      0)
    socket_.set_option(asio::socket_base::receive_buffer_size(rcvbuf));
  asio::socket_base::receive_buffer_size got;
  socket_.get_option(got);
  granted_ = got.value();
  boost::system::error_code ec;
  socket_.bind(ep, ec);
  if (ec == boost::system::errc::address_in_use) {
    const std::string who = udp_port_holder(ep.port());
    throw std::runtime_error("udp " + hp + ": cannot bind: port " + std::to_string(ep.port()) +
                             " is already in use" + (who.empty() ? "" : " by " + who) +
                             "; stop that process or choose another port (kinespec node "
                             "--record FILE records while it analyses)");
  }
  if (ec) throw std::runtime_error("udp " + hp + ": cannot bind: " + ec.message());
  socket_.non_blocking(true);
  // The kernel stamps each datagram as it arrives: a node that lets a batch gather
  // (--max-delay-us) then still knows, and reports, when each frame came in.
  const int on = 1;
  (void)::setsockopt(socket_.native_handle(), SOL_SOCKET, SO_TIMESTAMPNS, &on, sizeof on);
}

const std::vector<std::string_view>& UdpReceiver::receive_batch(std::size_t max) {
  constexpr std::size_t kSlot = 65536;  // any UDP datagram fits: 4 MiB for 64 slots
  max = std::min<std::size_t>(max, 64);
  batch_buf_.resize(64 * kSlot);
  batch_.clear();
  sources_.clear();
  times_.clear();
  mmsghdr msgs[64];
  iovec iov[64];
  sockaddr_storage from[64];
  alignas(cmsghdr) char control[64][CMSG_SPACE(sizeof(timespec))];
  for (std::size_t i = 0; i < max; ++i) {
    iov[i] = {batch_buf_.data() + i * kSlot, kSlot};
    msgs[i] = {};
    msgs[i].msg_hdr.msg_iov = &iov[i];
    msgs[i].msg_hdr.msg_iovlen = 1;
    msgs[i].msg_hdr.msg_name = &from[i];
    msgs[i].msg_hdr.msg_namelen = sizeof from[i];
    msgs[i].msg_hdr.msg_control = control[i];
    msgs[i].msg_hdr.msg_controllen = sizeof control[i];
  }
  const int n = ::recvmmsg(socket_.native_handle(), msgs, unsigned(max), MSG_DONTWAIT, nullptr);
  const std::uint64_t read_ns = now_ns();
  for (int i = 0; i < n; ++i) {
    batch_.emplace_back(batch_buf_.data() + std::size_t(i) * kSlot, msgs[i].msg_len);
    sources_.push_back(source_key(from[i]));
    std::uint64_t t = 0;
    for (cmsghdr* c = CMSG_FIRSTHDR(&msgs[i].msg_hdr); c; c = CMSG_NXTHDR(&msgs[i].msg_hdr, c))
      if (c->cmsg_level == SOL_SOCKET && c->cmsg_type == SCM_TIMESTAMPNS) {
        timespec ts;
        std::memcpy(&ts, CMSG_DATA(c), sizeof ts);
        t = std::uint64_t(ts.tv_sec) * 1000000000u + std::uint64_t(ts.tv_nsec);
      }
    times_.push_back(t && t <= read_ns ? t : read_ns);  // (no stamp, or the clock stepped back)
  }
  return batch_;
}

std::string UdpReceiver::describe() const {
  const auto ep = socket_.local_endpoint();
  return "udp " + ep.address().to_string() + ":" + std::to_string(ep.port());
}

Poller::Poller(const std::vector<zmq::socket_t*>& zs, const std::vector<int>& fds) {
  for (auto* s : zs) items_.push_back({s->handle(), 0, ZMQ_POLLIN, 0});
  for (int fd : fds) items_.push_back({nullptr, fd, ZMQ_POLLIN, 0});
}

bool Poller::wait(int timeout_ms) {
  for (auto& it : items_) it.revents = 0;
  if (items_.empty()) return false;
  try {
    return zmq::poll(items_.data(), items_.size(), std::chrono::milliseconds(timeout_ms)) > 0;
  } catch (const zmq::error_t& e) {
    if (e.num() != EINTR) throw;
    return false;
  }
}

void connect_socket(zmq::socket_t& sock, const std::string& ep) {
  check_zmq_endpoint(ep);
  try {
    sock.connect(ep);
  } catch (const zmq::error_t& e) {
    throw std::runtime_error("zmq " + ep + ": cannot connect: " + e.what());
  }
}

std::string bind_socket(zmq::socket_t& sock, const std::string& ep) {
  check_zmq_endpoint(ep);
  try {
    sock.bind(ep);
  } catch (const zmq::error_t& e) {
    throw std::runtime_error("zmq " + ep + ": cannot bind: " + e.what() +
                             (e.num() == EADDRINUSE
                                  ? " (another kinespec node? `ss -ltnp` shows who holds the "
                                    "port; choose another one)"
                                  : ""));
  }
  return sock.get(zmq::sockopt::last_endpoint);
}

}  // namespace kinespec::stream
