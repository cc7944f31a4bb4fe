#pragma once
/// \file nats.hpp
/// NATS as a transport between machines (docs/nats.md), through the C client libnats.
///
/// Subjects: a sender publishes each message of a stream on `kinespec.frames.<sender>.<token>`,
/// which the server maps (deterministic partitioning by the stream's token alone,
/// docs/nats/*.conf) onto one of N partition subjects `kinespec.p.<i>.<sender>.<token>`; a node
/// takes the partitions it owns (a static list, or leased through a JetStream key-value bucket:
/// PartitionLeases) and publishes each update on `kinespec.f.<token>` and its status on
/// `kinespec.status.<node>`. The payloads are the same protobuf messages as over UDP and ZeroMQ.
/// `<token>` is the stream id with each '.' written as "%2E" (a subject's token cannot hold one;
/// no stream id holds a '%'). `<sender>` is the sender's name (sender_name()): the servers'
/// authorization lets each sender publish under its own name only, and a node binds a stream to
/// the sender that described it, as it binds a UDP stream to its source address.
///
/// Threads: a node's frames and updates go over a connection its own loop drives (Connection::
/// Driven: the socket is polled with the node's others, no libnats thread between), its leases
/// over a connection of their own with libnats's threads (blocking requests on the lease
/// thread); senders and readers use libnats's threads.

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <string_view>
#include <thread>
#include <vector>

#include "nkeys.hpp"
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
/// The partition of a subject `kinespec.p.<i>.<sender>.<token>`, -1 if it is not one.
[[nodiscard]] int partition_of_subject(std::string_view subject) noexcept;
/// The partition the servers' mapping gives a stream's token: partition(N, ...) of nats-server,
/// FNV-1a (32 bits) of the token, modulo N.
[[nodiscard]] unsigned partition_of_token(std::string_view token, unsigned partitions) noexcept;

/// How a client proves who it is to the servers, and which servers it trusts (docs/nats.md,
/// "Who may do what"). Secrets come from files, never from the command line (where `ps` shows
/// them to every user of the machine); a secret file others can read is refused.
struct Credentials {
  std::string nkey_file;   ///< a user NKey seed (kinespec keygen --nats DIR)
  std::string creds_file;  ///< a user JWT and its seed (a server in operator mode)
  std::string user_file;   ///< "USER:PASSWORD" on its first line
  std::string tls_ca;      ///< the CA (PEM) the servers' certificates are checked against
  std::string tls_cert;    ///< this client's certificate (PEM), for servers that verify clients
  std::string tls_key;     ///< and its key (PEM)
  [[nodiscard]] bool tls() const noexcept {
    return !tls_ca.empty() || !tls_cert.empty() || !tls_key.empty();
  }
};

/// The sender's name in its frames' subjects (kinespec.frames.<sender>.<token>), which the
/// servers' authorization can tie to its credentials (each sender may publish only under its
/// own name): the public key of its NKey (or of a credentials file's seed), the user of a user
/// file, else "anon-" and 8 random hex digits (a server without authorization: any client may
/// claim any name there).
[[nodiscard]] std::string sender_name(const Credentials& c);

/// `urls` with any user:password@ replaced by "***@": for logs and errors.
[[nodiscard]] std::string redacted(std::string_view urls);

/// What a connection has been through (any thread).
struct ConnectionCounters {
  std::uint64_t disconnects = 0, reconnects = 0;
  std::uint64_t publish_failures = 0;  ///< messages libnats refused (closed, buffer full)
  std::uint64_t slow_consumer = 0;     ///< messages the server or client dropped for us
};

class ConnectOptions;  // (nats.cpp: libnats's options, each call checked)

/// A connection to one or more servers (`urls`: nats://HOST:PORT[,nats://HOST:PORT...]), as a
/// client named `name`. It reconnects without end (every 250 ms, to any server of the list
/// or of the cluster the server announced) and logs every loss and return; while it is away,
/// publishing buffers up to 8 MiB and then fails (counted). Throws std::runtime_error naming
/// the URLs when no server answers at start.
///
/// Threads: by default libnats reads and writes the socket on threads of its own and hands
/// each message over (a thread wake-up a message or two at light load: 20 us a frame on the
/// project's machine, more than the analysis). A connection made `Driven{wake_fd}` has none:
/// the caller's loop polls fd() (for writing too while wants_write()), and calls
/// process_read() / process_write(); what another thread (libnats's timer, reconnect, a
/// subscribe) needs written wakes that loop by writing 1 to `wake_fd` (an eventfd it polls).
/// flush() cannot be used on a driven connection from its loop's thread.
class Connection {
 public:
  struct Driven {
    int wake_fd = -1;
  };
  Connection(const std::string& urls, const std::string& name, const Credentials& credentials = {});
  Connection(const std::string& urls, const std::string& name, const Credentials& credentials,
             Driven driven);
  ~Connection();
  Connection(const Connection&) = delete;
  Connection& operator=(const Connection&) = delete;

  /// Never blocks; false if libnats refused the message (counted).
  bool publish(const std::string& subject, std::string_view bytes) noexcept;
  /// Sends what is buffered and waits up to `timeout` for the server's answer.
  bool flush(std::chrono::milliseconds timeout) noexcept;
  [[nodiscard]] ConnectionCounters counters() const noexcept;
  [[nodiscard]] const std::string& urls() const noexcept { return urls_; }
  [[nodiscard]] __natsConnection* get() const noexcept { return nc_; }

  // A driven connection's loop (one thread; call set_loop_thread() from it first):
  [[nodiscard]] bool driven() const noexcept { return driven_; }
  void set_loop_thread() noexcept { loop_thread_ = std::this_thread::get_id(); }
  /// The socket to poll, and whether for writing too; -1 while libnats does not read it (a
  /// lost connection: its socket is closed before a reconnect attaches a new one; polling the
  /// closed one returned at once, and a core spun until the server was back).
  [[nodiscard]] int fd() const noexcept {
    return want_read_.load(std::memory_order_acquire) ? fd_.load(std::memory_order_acquire) : -1;
  }
  [[nodiscard]] bool wants_write() const noexcept {
    return want_write_.load(std::memory_order_acquire);
  }
  void process_read() noexcept;
  /// Writes what is buffered if there is (the loop's own publishing asks for it: wants_write).
  void process_write() noexcept;
  /// Writes what is buffered, waiting up to `timeout` for the socket (a driven loop's end).
  void drain_writes(std::chrono::milliseconds timeout) noexcept;

 private:
  friend struct ConnectionEvents;  // libnats's callbacks (nats.cpp)
  friend struct LoopEvents;        // its event-loop adapter (a driven connection)
  void connect(const std::string& name, const Credentials& credentials);
  /// Who this client is (an NKey, a credentials file, a user) and TLS, set on `options`.
  void set_credentials(const ConnectOptions& options, const Credentials& credentials,
                       const std::string& urls);
  void wake_loop() noexcept;  // from another thread than the loop's
  std::string urls_;  // (redacted)
  std::unique_ptr<UserNKey> nkey_;  // --nats-nkey: signs the server's nonce
  __natsConnection* nc_ = nullptr;
  bool driven_ = false;
  int wake_fd_ = -1;
  std::thread::id loop_thread_;
  std::atomic<int> fd_{-1};
  std::atomic<bool> want_read_{false}, want_write_{false};
  std::atomic<std::uint64_t> disconnects_{0}, reconnects_{0}, publish_failures_{0},
      slow_consumer_{0};
};

/// Frames to `kinespec.frames.<sender_name(credentials)>.<token of the message's stream id>`
/// (the sender side of the partition mapping). A message whose stream id cannot be read is
/// refused (send() false).
[[nodiscard]] std::unique_ptr<Sink> make_nats_sink(const std::string& urls,
                                                   const std::string& name,
                                                   const Credentials& credentials = {});

/// The partition subjects a node takes frames from, on a driven connection (its loop reads
/// them). own() subscribes to a partition and sets until when its messages may be taken (the
/// lease's fence; forever for a static split); the messages of a partition whose fence has
/// passed are dropped when drained, not analysed (counted as fenced), and so is a message on a
/// partition its stream's token is not mapped to (published there directly: wrong_partition).
/// own() and disown() from any thread, drain() from the connection's loop.
class FrameInput {
 public:
  FrameInput(Connection& conn, unsigned partitions);
  ~FrameInput();
  FrameInput(const FrameInput&) = delete;
  FrameInput& operator=(const FrameInput&) = delete;

  [[nodiscard]] unsigned partitions() const noexcept { return unsigned(parts_.size()); }
  /// Takes partition p's messages until `until_ns` (CLOCK_MONOTONIC, mono_ns()); subscribes if
  /// it was not.
  void own(unsigned p, std::int64_t until_ns);
  /// Stops taking partition p (its queued messages are dropped as fenced) and unsubscribes.
  void disown(unsigned p);
  [[nodiscard]] bool owns(unsigned p) const noexcept;
  /// Whether partition p has a subscription (owned, or its fence passed and not yet disowned).
  [[nodiscard]] bool subscribed(unsigned p);
  /// Calls take(bytes, receive_ns, source) for each message the connection has read for a
  /// partition still owned, each partition's in arrival order; `source` stands for the sender
  /// (a hash of its name in the subject, never 0). Returns the messages taken.
  std::size_t drain(
      const std::function<void(std::string_view, std::uint64_t, std::uint64_t)>& take);

  [[nodiscard]] std::uint64_t fenced() const noexcept { return fenced_.load(); }
  [[nodiscard]] std::uint64_t wrong_partition() const noexcept { return wrong_partition_.load(); }

 private:
  struct Partition {
    std::atomic<std::int64_t> until_ns{0};
    __natsSubscription* sub = nullptr;  // (subs_mutex_)
  };
  Connection& conn_;
  std::vector<Partition> parts_;
  std::mutex subs_mutex_;
  std::atomic<std::uint64_t> fenced_{0}, wrong_partition_{0};
};

/// A node's NATS input: its driven connection's socket polled with the node's others, what it
/// reads for the owned partitions taken each round, and what the round published written at
/// its end (MessageInput::end_round).
[[nodiscard]] std::unique_ptr<MessageInput> make_frame_input(Connection& conn, FrameInput& in);

/// CLOCK_MONOTONIC in ns (the fences' clock).
[[nodiscard]] std::int64_t mono_ns() noexcept;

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
  void let_go(unsigned p, bool tell_server = true);  // (false: it lapses in a TTL)
  /// The bucket did not take this node's sign of life (`status`): said once per outage; a
  /// bucket that is gone is made again.
  void lost_bucket(int status);
  /// The bucket is another than the one the leases held were written to (its revisions started
  /// again): those leases are gone, and no partition is taken until every old fence has passed.
  void bucket_made_anew(std::int64_t asked_ns);
  /// When the bucket's stream was made (UTC ns), 0 if it cannot be asked.
  [[nodiscard]] std::int64_t bucket_creation_time();
  /// The lease's revision if the bucket says this node holds it (a write whose answer was
  /// lost), else 0.
  [[nodiscard]] std::uint64_t revision_if_ours(unsigned p);
  /// Until when a lease written after `asked_ns` is surely ours.
  [[nodiscard]] std::int64_t fence(std::int64_t asked_ns) const;
  Connection& conn_;
  FrameInput& input_;
  LeaseConfig config_;
  __jsCtx* js_ = nullptr;
  __kvStore* leases_ = nullptr;
  std::vector<std::uint64_t> revision_;  // of each lease held (0: not held)
  std::uint64_t last_revision_ = 0;      // the highest this node wrote to the bucket
  std::int64_t hold_until_ = 0;          // a bucket made anew: take nothing before (mono_ns)
  bool unreachable_ = false;             // the last sign of life was not taken
  std::int64_t bucket_created_ = 0;      // the bucket's stream's creation time, as last seen
  std::uint64_t seen_reconnects_ = 0;    // the lease connection's, at the last round
  unsigned start_;  // where this node's walk over the partitions begins (a hash of its name)
  std::atomic<unsigned> held_{0}, live_{1};
  std::atomic<bool> stop_{false};
  std::mutex wake_mutex_;
  std::condition_variable wake_;
  std::thread thread_;
};

}  // namespace kinespec::stream::nats
