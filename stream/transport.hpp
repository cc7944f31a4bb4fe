#pragma once
#include <sys/socket.h>
/// \file transport.hpp
/// Sending and receiving datagrams / messages: UDP through Boost.Asio, ZeroMQ through cppzmq.
/// Every class is a move-only RAII owner; sockets are used by the thread that owns them.

#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/udp.hpp>
#include <chrono>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>
#include <zmq.hpp>

#include "curve.hpp"
#include "datagram_keys.hpp"

namespace kinespec::stream {

/// "HOST:PORT" -> address and port (numeric IPv4/IPv6 or a name that resolves), for a socket of
/// any kind (UDP here, the dashboard's HTTP). Throws std::invalid_argument naming the text.
struct HostPort {
  boost::asio::ip::address address;
  unsigned short port = 0;
};
[[nodiscard]] HostPort parse_host_port(const std::string& host_port);
/// The same as a UDP endpoint.
[[nodiscard]] boost::asio::ip::udp::endpoint parse_udp_endpoint(const std::string& host_port);

/// Where messages go. send() never blocks: it returns false if the message could not be
/// handed to the transport (ZeroMQ high-water mark reached, UDP buffer full).
class Sink {
 public:
  virtual ~Sink() = default;
  [[nodiscard]] virtual bool send(std::string_view bytes) = 0;
  [[nodiscard]] virtual std::string describe() const = 0;
};

/// UDP datagrams to HOST:PORT, each signed with the first of `keys` unless they are empty.
[[nodiscard]] std::unique_ptr<Sink> make_udp_sink(const std::string& host_port,
                                                  DatagramKeys keys = {});
/// ZeroMQ PUSH socket connected to `endpoint` (a node's or recorder's PULL), a CURVE client if
/// `curve` is enabled.
[[nodiscard]] std::unique_ptr<Sink> make_zmq_push_sink(zmq::context_t& ctx,
                                                       const std::string& endpoint,
                                                       const CurveClient& curve = {});
/// ZeroMQ PUB socket bound to `endpoint` (a node's SUB connects).
[[nodiscard]] std::unique_ptr<Sink> make_zmq_pub_sink(zmq::context_t& ctx,
                                                      const std::string& endpoint);

/// Where a node's messages go: a topic ("f/<stream>" for a FeatureUpdate, "status" for the
/// NodeStatus) and the protobuf body. send() never blocks: a message the transport cannot take
/// now is dropped for it (ZeroMQ: per subscriber past its high-water mark). One thread.
/// ZeroMQ PUB here; NATS in nats.hpp.
class MessageOutput {
 public:
  virtual ~MessageOutput() = default;
  virtual void send(std::string_view topic, std::string_view body) noexcept = 0;
  [[nodiscard]] virtual std::string describe() const = 0;
};
/// A bound ZeroMQ PUB socket (set up by its owner: high-water mark, CURVE) as an output: the
/// topic as the first frame, the body as the second.
[[nodiscard]] std::unique_ptr<MessageOutput> make_zmq_pub_output(std::unique_ptr<zmq::socket_t> pub,
                                                                 std::string endpoint);

/// A sender's address and port as one key: IPv4 (1 << 48 | address << 16 | port), IPv6 a hash
/// of both with the top bit set; 0 is kept for "unknown" (ZeroMQ inputs).
[[nodiscard]] std::uint64_t source_key(const sockaddr_storage& a) noexcept;

/// A UDP socket bound to HOST:PORT, read without blocking. Port 0 picks a free port.
/// The receive buffer is what rides out a stall of the reader: 32 MiB hold ~50000 datagrams of
/// ~500 bytes, 0.85 s of 500 performers at 120 Hz (each takes ~0.65 KiB of kernel memory), more
/// than the longest stalls measured (~160 ms: a page fault storm, a busy VM). The size is asked
/// with SO_RCVBUFFORCE (root, CAP_NET_ADMIN) and otherwise SO_RCVBUF, which net.core.rmem_max caps;
/// receive_buffer_bytes() says what the kernel granted.
class UdpReceiver {
 public:
  static constexpr int kDefaultReceiveBufferBytes = 32 << 20;
  explicit UdpReceiver(const std::string& host_port,
                       int receive_buffer_bytes = kDefaultReceiveBufferBytes);
  /// The buffer the kernel granted (Asio halves Linux's getsockopt figure, which counts the
  /// kernel's own bookkeeping twice: this is the size that was set).
  [[nodiscard]] int receive_buffer_bytes() { return granted_; }
  /// Up to `max` waiting datagrams at once (one recvmmsg system call on the Asio socket's
  /// descriptor), as views valid until the next call. Empty if none is waiting.
  [[nodiscard]] const std::vector<std::string_view>& receive_batch(std::size_t max = 64);
  /// The sender of each datagram of the last receive_batch() (address and port as one key,
  /// source_key(); never 0).
  [[nodiscard]] const std::vector<std::uint64_t>& batch_sources() const { return sources_; }
  /// When each datagram of the last receive_batch() arrived, as the kernel stamped it (ns since
  /// the epoch, the clock of now_ns()): however long it waited in the socket to be read. The
  /// time of the read where the kernel gave no stamp or its stamp is later.
  [[nodiscard]] const std::vector<std::uint64_t>& batch_times() const { return times_; }
  [[nodiscard]] int native_handle() { return socket_.native_handle(); }
  [[nodiscard]] unsigned short port() const { return socket_.local_endpoint().port(); }
  [[nodiscard]] std::string describe() const;

 private:
  boost::asio::io_context io_;
  boost::asio::ip::udp::socket socket_;
  std::vector<char> batch_buf_;  // receive_batch(): 64 slots of 64 KiB
  std::vector<std::string_view> batch_;
  std::vector<std::uint64_t> sources_;
  std::vector<std::uint64_t> times_;
  int granted_ = 0;
};

/// Where a node's messages come from: a ZeroMQ socket (PULL, SUB), a UDP socket, a NATS
/// connection (nats.hpp). The node's loop polls each input's item with its others and lets the
/// inputs that are ready take what is there, a bounded batch a round, so that no input starves
/// the others. A new transport is one more implementation. One thread (the loop's).
class MessageInput {
 public:
  /// A message's bytes as received, when it arrived (now_ns()'s clock), and its sender
  /// (source_key(); 0 where the transport does not tell).
  using Take =
      std::function<void(std::string_view bytes, std::uint64_t receive_ns, std::uint64_t source)>;
  virtual ~MessageInput() = default;
  /// What to poll, asked before each wait: a ZeroMQ socket, or a file descriptor (-1: none
  /// now); ZMQ_POLLIN, and ZMQ_POLLOUT while the input has something to write.
  [[nodiscard]] virtual zmq::pollitem_t poll_item() = 0;
  /// After a wait that found the item ready (`revents`): takes what is there.
  virtual void receive(short revents, const Take& take) = 0;
  /// After the round's updates were published: an input whose connection also carries the
  /// node's output writes them (NATS).
  virtual void end_round() {}
  [[nodiscard]] virtual std::string describe() const = 0;
};

/// A bound or connected ZeroMQ socket (PULL, SUB: set up by its owner) as an input: up to 4096
/// messages a round, each stamped when it is read.
[[nodiscard]] std::unique_ptr<MessageInput> make_zmq_input(std::unique_ptr<zmq::socket_t> socket,
                                                           std::string describe);

/// A UDP socket as an input: up to 64 recvmmsg calls of 64 datagrams a round, each with the
/// kernel's arrival stamp and its sender.
class UdpInput final : public MessageInput {
 public:
  explicit UdpInput(std::unique_ptr<UdpReceiver> receiver) : receiver_(std::move(receiver)) {}
  [[nodiscard]] zmq::pollitem_t poll_item() override;
  void receive(short revents, const Take& take) override;
  [[nodiscard]] std::string describe() const override;
  [[nodiscard]] UdpReceiver& receiver() noexcept { return *receiver_; }

 private:
  std::unique_ptr<UdpReceiver> receiver_;
};

/// zmq_poll over a fixed set of ZeroMQ sockets and file descriptors, its item list built once
/// (no allocation per wait). Items are numbered zmq sockets first, then fds. One thread.
class Poller {
 public:
  Poller(const std::vector<zmq::socket_t*>& zmq_sockets, const std::vector<int>& fds);
  explicit Poller(std::vector<zmq::pollitem_t> items) : items_(std::move(items)) {}
  /// Item i polls `item` from the next wait() on (an input's, which may change: MessageInput).
  void set_item(std::size_t i, const zmq::pollitem_t& item) { items_[i] = item; }
  [[nodiscard]] short revents(std::size_t i) const { return items_[i].revents; }
  /// Blocks up to `timeout_ms` until an item is readable; false if none is (timeout, EINTR).
  bool wait(int timeout_ms);
  /// Whether item i was readable (writable) at the last wait().
  [[nodiscard]] bool readable(std::size_t i) const { return (items_[i].revents & ZMQ_POLLIN) != 0; }
  [[nodiscard]] bool writable(std::size_t i) const {
    return (items_[i].revents & ZMQ_POLLOUT) != 0;
  }
  /// Item i (a file descriptor's) polls `fd` from the next wait() on (-1: nothing), for writing
  /// too if `write` (a socket that changes: a reconnect).
  void set_fd(std::size_t i, int fd, bool write) {
    items_[i].fd = fd;
    items_[i].events = short(fd < 0 ? 0 : ZMQ_POLLIN | (write ? ZMQ_POLLOUT : 0));
  }

 private:
  std::vector<zmq::pollitem_t> items_;
};

/// Stopping, a reader (the node, record, subscribe) first takes what has already arrived (a
/// datagram waiting in its socket, a ZeroMQ message on its way): it reads on until its inputs
/// have been quiet for kDrainQuiet, for kDrainMax at most (a sender that goes on does not hold
/// the stop).
inline constexpr std::chrono::milliseconds kDrainQuiet{20};
inline constexpr std::chrono::milliseconds kDrainMax{100};

/// Throws std::invalid_argument saying what is expected unless `endpoint` is tcp://HOST:PORT,
/// ipc://PATH or inproc://NAME.
void check_zmq_endpoint(const std::string& endpoint);

/// "process PID (NAME)" holding a UDP socket on `port` (from /proc), "" if none is found.
[[nodiscard]] std::string udp_port_holder(unsigned port);

/// Connects `sock` to `endpoint` (checked as check_zmq_endpoint does). Throws
/// std::runtime_error / std::invalid_argument naming the endpoint.
void connect_socket(zmq::socket_t& sock, const std::string& endpoint);

/// Binds or connects `sock` to `endpoint`; for "tcp://HOST:0" binding picks a free port and the
/// return value is the endpoint actually bound. Throws std::runtime_error naming the endpoint.
std::string bind_socket(zmq::socket_t& sock, const std::string& endpoint);

}  // namespace kinespec::stream
