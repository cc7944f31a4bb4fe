#pragma once
/// \file nats.hpp
/// NATS as a transport between machines (docs/nats.md), through the C client libnats.
///
/// Subjects: a sender publishes each message of a stream on `kinespec.frames.<token>`, which the
/// server maps (deterministic partitioning, docs/nats/*.conf) onto one of N partition subjects
/// `kinespec.p.<i>.<token>`; a node takes the partitions it owns (a static list, or leased through
/// a JetStream key-value bucket: PartitionLeases) and publishes each update on
/// `kinespec.f.<token>` and its status on `kinespec.status.<node>`. The payloads are the same
/// protobuf messages as over UDP and ZeroMQ. `<token>` is the stream id with each '.' written as
/// "%2E" (a subject's token cannot hold one; no stream id holds a '%').
///
/// Threads: libnats runs its own (reading, flushing, delivering subscriptions). A Connection may
/// be published on from any thread; FrameInput hands what its subscriptions deliver to the one
/// thread that drains it through a queue and an eventfd that is readable while the queue holds
/// messages, so the node's poll loop waits on NATS as on a socket.

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <string_view>
#include <thread>
#include <vector>

#include "transport.hpp"

struct __natsConnection;
struct __natsSubscription;
struct __kvStore;
struct __jsCtx;

namespace kinespec::stream::nats {

inline constexpr std::string_view kFramesPrefix = "kinespec.frames.";
inline constexpr std::string_view kPartitionPrefix = "kinespec.p.";
inline constexpr std::string_view kUpdatesPrefix = "kinespec.f.";
inline constexpr std::string_view kStatusPrefix = "kinespec.status.";
/// Partitions of the shipped server configurations (docs/nats/*.conf: partition(16, 1)).
inline constexpr unsigned kDefaultPartitions = 16;

/// The subject token of a stream id ('.' -> "%2E"), and back.
[[nodiscard]] std::string subject_token(std::string_view stream_id);
[[nodiscard]] std::string stream_of_token(std::string_view token);
/// The partition of a subject `kinespec.p.<i>.<token>`, -1 if it is not one.
[[nodiscard]] int partition_of_subject(std::string_view subject) noexcept;

/// What a connection has been through (any thread).
struct ConnectionCounters {
  std::uint64_t disconnects = 0, reconnects = 0;
  std::uint64_t publish_failures = 0;  ///< messages libnats refused (closed, buffer full)
  std::uint64_t slow_consumer = 0;     ///< messages the server or client dropped for us
};

/// A connection to one or more servers (`urls`: nats://HOST:PORT[,nats://HOST:PORT...]), as a
/// client named `name`. It reconnects without end (every 250 ms, to any server of the list
/// or of the cluster the server announced) and logs every loss and return; while it is away,
/// publishing buffers up to 8 MiB and then fails (counted). Throws std::runtime_error naming
/// the URLs when no server answers at start.
class Connection {
 public:
  Connection(const std::string& urls, const std::string& name);
  ~Connection();
  Connection(const Connection&) = delete;
  Connection& operator=(const Connection&) = delete;

  /// Never blocks; false if libnats refused the message (counted).
  bool publish(const std::string& subject, std::string_view bytes) noexcept;
  /// Sends what is buffered and waits up to `timeout` for the server's answer.
  bool flush(std::chrono::milliseconds timeout) noexcept;
  [[nodiscard]] bool connected() const noexcept;
  [[nodiscard]] ConnectionCounters counters() const noexcept;
  [[nodiscard]] const std::string& urls() const noexcept { return urls_; }
  [[nodiscard]] __natsConnection* get() const noexcept { return nc_; }

 private:
  friend struct ConnectionEvents;  // libnats's callbacks (nats.cpp)
  std::string urls_;
  __natsConnection* nc_ = nullptr;
  std::atomic<std::uint64_t> disconnects_{0}, reconnects_{0}, publish_failures_{0},
      slow_consumer_{0};
};

/// Frames to `kinespec.frames.<token of the message's stream id>` (the sender side of the
/// partition mapping). A message whose stream id cannot be read is refused (send() false).
[[nodiscard]] std::unique_ptr<Sink> make_nats_sink(const std::string& urls,
                                                   const std::string& name);

/// The partition subjects a node takes frames from. own() subscribes to a partition and sets
/// until when its messages may be taken (the lease's fence; forever for a static list); a
/// message of a partition whose fence has passed is dropped when drained, not analysed (counted
/// as fenced). Subscribing runs on libnats's delivery thread; drain() on one other thread.
class FrameInput {
 public:
  /// At most `max_queued` messages wait for drain(); more are dropped (counted as overflowed).
  FrameInput(Connection& conn, unsigned partitions, std::size_t max_queued = 200000);
  ~FrameInput();
  FrameInput(const FrameInput&) = delete;
  FrameInput& operator=(const FrameInput&) = delete;

  [[nodiscard]] unsigned partitions() const noexcept { return unsigned(parts_.size()); }
  /// Takes partition p's messages until `until_ns` (CLOCK_MONOTONIC, mono_ns()); subscribes if
  /// it was not. Any thread.
  void own(unsigned p, std::int64_t until_ns);
  /// Stops taking partition p (its queued messages are dropped as fenced) and unsubscribes.
  void disown(unsigned p);
  [[nodiscard]] bool owns(unsigned p) const noexcept;
  /// Readable while messages are queued.
  [[nodiscard]] int fd() const noexcept { return fd_; }
  /// Calls take(bytes, receive_ns) for each queued message of a partition still owned, in
  /// arrival order. The bytes live until the next drain(). Returns the messages taken.
  template <class F>
  std::size_t drain(F&& take);

  [[nodiscard]] std::uint64_t overflowed() const noexcept { return overflowed_.load(); }
  [[nodiscard]] std::uint64_t fenced() const noexcept { return fenced_.load(); }

 private:
  struct Item {
    std::size_t offset, size;
    std::uint64_t receive_ns;
    unsigned partition;
  };
  struct Partition {
    std::atomic<std::int64_t> until_ns{0};
    __natsSubscription* sub = nullptr;  // (guarded by subs_mutex_)
  };
  friend struct InputEvents;  // libnats's callback (nats.cpp)
  void push(unsigned partition, const char* data, std::size_t size);
  void swap_queue();
  Connection& conn_;
  std::vector<Partition> parts_;
  std::mutex subs_mutex_;
  std::condition_variable subs_done_;
  int live_subs_ = 0;  // subscriptions whose completion callback has not run (subs_mutex_)
  int fd_ = -1;
  std::size_t max_queued_;
  std::mutex queue_mutex_;
  std::string bytes_in_, bytes_out_;  // the producer's and the consumer's side
  std::vector<Item> items_in_, items_out_;
  std::atomic<std::uint64_t> overflowed_{0}, fenced_{0};
};

/// CLOCK_MONOTONIC in ns (the fences' clock).
[[nodiscard]] std::int64_t mono_ns() noexcept;

template <class F>
std::size_t FrameInput::drain(F&& take) {
  swap_queue();
  const std::int64_t now = mono_ns();
  std::size_t taken = 0;
  for (const Item& it : items_out_) {
    if (parts_[it.partition].until_ns.load(std::memory_order_acquire) < now) {
      fenced_.fetch_add(1, std::memory_order_relaxed);
      continue;
    }
    take(std::string_view(bytes_out_).substr(it.offset, it.size), it.receive_ns);
    ++taken;
  }
  return taken;
}

/// Where a node's updates and status go over NATS: topic "f/<stream>" on `kinespec.f.<token>`,
/// "status" on `kinespec.status.<node>`.
class UpdatePublisher final : public MessageOutput {
 public:
  UpdatePublisher(Connection& conn, const std::string& node_name);
  void send(std::string_view topic, std::string_view body) noexcept override;
  [[nodiscard]] std::string describe() const override { return "nats " + conn_.urls(); }

 private:
  Connection& conn_;
  std::string status_subject_;
  std::string subject_;  // reused
};

/// Nodes' updates and status, read from NATS (kinespec subscribe --nats): each message as the
/// topic a ZeroMQ subscriber of a node sees ("f/<stream>", "status") and its body, whichever
/// node sent it. Holds at most 100000 unread messages (more are dropped, counted).
class UpdateReader {
 public:
  explicit UpdateReader(Connection& conn);
  ~UpdateReader();
  UpdateReader(const UpdateReader&) = delete;
  UpdateReader& operator=(const UpdateReader&) = delete;
  /// The next message, waiting up to `timeout`; false if none came.
  bool next(std::string& topic, std::string& body, std::chrono::milliseconds timeout);
  [[nodiscard]] std::uint64_t dropped() const noexcept { return dropped_.load(); }

 private:
  friend struct ReaderEvents;  // libnats's callback (nats.cpp)
  void close() noexcept;       // unsubscribes; returns when no callback runs any more
  std::vector<__natsSubscription*> subs_;
  std::mutex mutex_;
  std::condition_variable arrived_;
  std::vector<std::pair<std::string, std::string>> queue_;  // (topic, body), a ring
  std::size_t head_ = 0, size_ = 0;
  int live_subs_ = 0;  // (mutex_) subscriptions whose completion callback has not run
  std::atomic<std::uint64_t> dropped_{0};
};

struct LeaseConfig {
  std::string node_name;  ///< unique among the nodes (the lease's value)
  double ttl_s = 2.0;     ///< a lease not renewed for this long expires
  std::string bucket = "kinespec_leases";
  int replicas = 1;  ///< of the bucket, when this node creates it (3 in a cluster)
};

/// Partition ownership through JetStream key-value leases (docs/nats.md, "Partitions"). A
/// thread, every ttl / 4:
///  - says the node is alive (key `node.<name>` of the bucket, expiring with the TTL), and
///    counts the live nodes n;
///  - renews each lease it holds (`part.<i>`, an update at the revision it wrote last: a
///    revision that moved means someone else holds it, and it is let go at once), and moves the
///    partition's fence to when the lease can expire at the earliest (the time the renewal was
///    asked + the TTL, less a tenth);
///  - takes free partitions (a create, which fails while another holds the key) until it holds
///    ceil(P / n), starting at a place of its own so nodes do not race for the same ones; holding
///    more (a node joined), it lets the extra go (fence first, then the key deleted).
/// A lease that cannot be renewed (the bucket out of reach) fences itself when its time is up,
/// so no partition is taken by two nodes at once while the clocks run at the same rate.
class PartitionLeases {
 public:
  PartitionLeases(Connection& conn, FrameInput& input, LeaseConfig config);
  ~PartitionLeases();  // lets every lease go (deleted: the others take them at once)
  PartitionLeases(const PartitionLeases&) = delete;
  PartitionLeases& operator=(const PartitionLeases&) = delete;

  [[nodiscard]] unsigned held() const noexcept { return held_.load(); }
  [[nodiscard]] unsigned live_nodes() const noexcept { return live_.load(); }

 private:
  [[nodiscard]] int open_bucket();  // a natsStatus
  void run();
  void round();
  void renew(std::int64_t asked_ns);
  void take_free(unsigned share, std::int64_t asked_ns);
  void let_go(unsigned p);
  /// Until when a lease written after `asked_ns` is surely ours.
  [[nodiscard]] std::int64_t fence(std::int64_t asked_ns) const;
  Connection& conn_;
  FrameInput& input_;
  LeaseConfig config_;
  __jsCtx* js_ = nullptr;
  __kvStore* leases_ = nullptr;
  std::vector<std::uint64_t> revision_;  // of each lease held (0: not held)
  unsigned start_;  // where this node's walk over the partitions begins (a hash of its name)
  std::atomic<unsigned> held_{0}, live_{1};
  std::atomic<bool> stop_{false};
  std::mutex wake_mutex_;
  std::condition_variable wake_;
  std::thread thread_;
};

}  // namespace kinespec::stream::nats
