#include "nats.hpp"

#include <nats/nats.h>
#include <poll.h>
#include <time.h>
#include <unistd.h>

#include <sodium.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <sstream>
#include <functional>
#include <set>
#include <stdexcept>

#include "datagram_keys.hpp"
#include "log.hpp"
#include "wire.hpp"

namespace kinespec::stream::nats {

namespace {

std::string status_text(natsStatus s) { return natsStatus_GetText(s); }

std::string seconds_text(double s) {
  char b[32];
  std::snprintf(b, sizeof b, "%g", s);
  return b;
}

void append_token(std::string& subject, std::string_view stream_id) {
  for (char c : stream_id) {
    if (c == '.')
      subject += "%2E";
    else
      subject += c;
  }
}

}  // namespace

std::int64_t mono_ns() noexcept {
  timespec ts{};
  ::clock_gettime(CLOCK_MONOTONIC, &ts);
  return std::int64_t(ts.tv_sec) * 1000000000 + ts.tv_nsec;
}

std::string subject_token(std::string_view stream_id) {
  std::string t;
  append_token(t, stream_id);
  return t;
}

std::string stream_of_token(std::string_view token) {
  std::string id;
  id.reserve(token.size());
  for (std::size_t i = 0; i < token.size(); ++i) {
    if (token.compare(i, 3, "%2E") == 0) {
      id += '.';
      i += 2;
    } else {
      id += token[i];
    }
  }
  return id;
}

namespace {
/// A partition subject's pieces: kinespec.p.<partition>.<sender>.<token>.
struct PartitionSubject {
  int partition = -1;
  std::string_view sender, token;
};

PartitionSubject parse_partition_subject(std::string_view subject) noexcept {
  PartitionSubject out;
  if (subject.substr(0, kPartitionPrefix.size()) != kPartitionPrefix) return out;
  subject.remove_prefix(kPartitionPrefix.size());
  int p = 0;
  std::size_t i = 0;
  for (; i < subject.size() && subject[i] >= '0' && subject[i] <= '9' && i < 6; ++i)
    p = p * 10 + (subject[i] - '0');
  if (i == 0 || i >= subject.size() || subject[i] != '.') return out;
  subject.remove_prefix(i + 1);
  const std::size_t dot = subject.find('.');
  if (dot == 0 || dot == std::string_view::npos || dot + 1 >= subject.size() ||
      subject.find('.', dot + 1) != std::string_view::npos)
    return out;
  out.partition = p;
  out.sender = subject.substr(0, dot);
  out.token = subject.substr(dot + 1);
  return out;
}

std::uint32_t fnv1a32(std::string_view s) noexcept {
  std::uint32_t h = 0x811C9DC5u;
  for (unsigned char c : s) h = (h ^ c) * 0x01000193u;
  return h;
}

/// What stands for a sender in the shards' source binding: 64 bits of its name, never 0 (a
/// sender's name is its NKey's public key: another sender cannot choose one that collides).
std::uint64_t sender_source(std::string_view name) noexcept {
  std::uint64_t h = 0xCBF29CE484222325ull;
  for (unsigned char c : name) h = (h ^ c) * 0x100000001B3ull;
  return h | 1;
}
}  // namespace

int partition_of_subject(std::string_view subject) noexcept {
  return parse_partition_subject(subject).partition;
}

unsigned partition_of_token(std::string_view token, unsigned partitions) noexcept {
  return partitions ? fnv1a32(token) % partitions : 0;
}

// ---------------------------------------------------------------------------------------------
// Connection

struct ConnectionEvents {
  static void disconnected(natsConnection* nc, void* self) {
    auto& c = *static_cast<Connection*>(self);
    if (natsConnection_IsClosed(nc)) return;  // (closed by us)
    c.disconnects_.fetch_add(1, std::memory_order_relaxed);
    log(LogLevel::warn, "nats: lost the connection to the server; reconnecting (" + c.urls_ + ")");
  }
  static void reconnected(natsConnection* nc, void* self) {
    auto& c = *static_cast<Connection*>(self);
    c.reconnects_.fetch_add(1, std::memory_order_relaxed);
    char url[256] = "";
    (void)natsConnection_GetConnectedUrl(nc, url, sizeof url);
    log(LogLevel::warn, std::string("nats: reconnected to ") + url);
  }
  static void error(natsConnection*, natsSubscription*, natsStatus s, void* self) {
    auto& c = *static_cast<Connection*>(self);
    if (s == NATS_SLOW_CONSUMER) {
      if (c.slow_consumer_.fetch_add(1, std::memory_order_relaxed) == 0)
        log(LogLevel::warn,
            "nats: messages dropped because they were not taken fast enough (slow consumer); "
            "further ones are only counted");
      return;
    }
    log(LogLevel::warn, "nats: " + status_text(s));
  }
};

Connection::Connection(const std::string& urls, const std::string& name,
                       const Credentials& credentials)
    : urls_(urls) {
  connect(name, credentials);
}

Connection::Connection(const std::string& urls, const std::string& name,
                       const Credentials& credentials, Driven driven)
    : urls_(urls), driven_(true), wake_fd_(driven.wake_fd) {
  connect(name, credentials);
}

std::string redacted(std::string_view urls) {
  std::string out;
  for (std::size_t at = 0; at <= urls.size();) {
    const std::size_t comma = std::min(urls.find(',', at), urls.size());
    std::string_view u = urls.substr(at, comma - at);
    const std::size_t scheme = u.find("://");
    const std::size_t host = scheme == std::string_view::npos ? 0 : scheme + 3;
    const std::size_t userinfo = u.find('@', host);
    if (!out.empty() || at > 0) out += ',';
    if (userinfo != std::string_view::npos && u.find('/', host) > userinfo) {
      out.append(u.substr(0, host)).append("***").append(u.substr(userinfo));
    } else {
      out.append(u);
    }
    at = comma + 1;
  }
  return out;
}

namespace {
std::string first_line_of_private_file(const std::string& path, const char* what) {
  require_private_key_file(path);
  std::ifstream in(path);
  std::string line;
  if (!in || !std::getline(in, line)) throw std::runtime_error(path + ": cannot read " + what);
  while (!line.empty() && (line.back() == '\r' || line.back() == ' ')) line.pop_back();
  return line;
}

std::string read_whole(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error(path + ": cannot open");
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}
}  // namespace

std::string sender_name(const Credentials& c) {
  if (!c.nkey_file.empty()) return UserNKey::load(c.nkey_file).public_key();
  if (!c.creds_file.empty()) {
    require_private_key_file(c.creds_file);
    return UserNKey::from_text(read_whole(c.creds_file), c.creds_file).public_key();
  }
  if (!c.user_file.empty()) {
    const std::string line = first_line_of_private_file(c.user_file, "USER:PASSWORD");
    return subject_token(line.substr(0, line.find(':')));
  }
  if (sodium_init() < 0) throw std::runtime_error("libsodium cannot be initialised");
  char hex[9];
  std::snprintf(hex, sizeof hex, "%08x", randombytes_random());
  return std::string("anon-") + hex;
}

/// libnats's nonce signer for a connection with an NKey (natsOptions_SetNKey).
struct NKeySigner {
  static natsStatus sign(char** /*error*/, unsigned char** signature, int* length,
                         const char* nonce, void* closure) {
    const auto sig = static_cast<const UserNKey*>(closure)->sign(nonce);
    auto* out = static_cast<unsigned char*>(std::malloc(sig.size()));  // (libnats frees it)
    if (!out) return NATS_NO_MEMORY;
    std::memcpy(out, sig.data(), sig.size());
    *signature = out;
    *length = int(sig.size());
    return NATS_OK;
  }
};

// libnats's event-loop adapter for a driven connection (as its libevent adapter, with the
// caller's poll loop for the event loop): the socket and whether it is to be polled for writing.
struct LoopEvents {
  static natsStatus attach(void** user, void* loop, natsConnection*, natsSock socket) {
    auto& c = *static_cast<Connection*>(loop);
    *user = &c;
    c.fd_.store(int(socket), std::memory_order_release);
    c.want_read_.store(true, std::memory_order_release);
    c.wake_loop();  // (a reconnect: the loop polls the new socket)
    return NATS_OK;
  }
  static natsStatus read(void* user, bool add) {  // (false: the connection is lost)
    auto& c = *static_cast<Connection*>(user);
    c.want_read_.store(add, std::memory_order_release);
    c.wake_loop();
    return NATS_OK;
  }
  static natsStatus write(void* user, bool add) {
    auto& c = *static_cast<Connection*>(user);
    const bool was = c.want_write_.exchange(add, std::memory_order_acq_rel);
    if (add && !was) c.wake_loop();
    return NATS_OK;
  }
  static natsStatus detach(void* user) {
    auto& c = *static_cast<Connection*>(user);
    c.fd_.store(-1, std::memory_order_release);
    c.want_read_.store(false, std::memory_order_release);
    c.want_write_.store(false, std::memory_order_release);
    return NATS_OK;
  }
};

/// natsOptions owned (destroyed on every way out), and each call checked: a failure throws
/// naming the servers and what was set.
class ConnectOptions {
 public:
  explicit ConnectOptions(std::string where) : where_(std::move(where)) {
    check(natsOptions_Create(&opts_), "options");
  }
  ~ConnectOptions() { natsOptions_Destroy(opts_); }
  ConnectOptions(const ConnectOptions&) = delete;
  ConnectOptions& operator=(const ConnectOptions&) = delete;
  void check(natsStatus s, const char* what) const {
    if (s == NATS_OK) return;
    const char* last = nats_GetLastError(nullptr);
    throw std::runtime_error(std::string("nats ") + where_ + ": " + what + ": " + status_text(s) +
                             (last && *last ? std::string(" (") + last + ")" : ""));
  }
  [[nodiscard]] natsOptions* get() const noexcept { return opts_; }

 private:
  std::string where_;
  natsOptions* opts_ = nullptr;
};

void Connection::set_credentials(const ConnectOptions& o, const Credentials& cr,
                                 const std::string& urls) {
  if (int(!cr.nkey_file.empty()) + int(!cr.creds_file.empty()) + int(!cr.user_file.empty()) > 1)
    throw std::invalid_argument("nats: give one of --nats-nkey, --nats-creds, --nats-user-file");
  if (!cr.nkey_file.empty()) {
    nkey_ = std::make_unique<UserNKey>(UserNKey::load(cr.nkey_file));
    o.check(natsOptions_SetNKey(o.get(), nkey_->public_key().c_str(), &NKeySigner::sign,
                                nkey_.get()),
            "the NKey");
  } else if (!cr.creds_file.empty()) {
    require_private_key_file(cr.creds_file);
    o.check(natsOptions_SetUserCredentialsFromFiles(o.get(), cr.creds_file.c_str(), nullptr),
            "the credentials file");
  } else if (!cr.user_file.empty()) {
    const std::string line = first_line_of_private_file(cr.user_file, "USER:PASSWORD");
    const auto colon = line.find(':');
    if (colon == std::string::npos || colon == 0)
      throw std::runtime_error(cr.user_file + ": its first line is not USER:PASSWORD");
    o.check(natsOptions_SetUserInfo(o.get(), line.substr(0, colon).c_str(),
                                    line.c_str() + colon + 1),
            "the user");
  }
  if (!cr.tls() && urls.find("tls://") == std::string::npos) return;
  o.check(natsOptions_SetSecure(o.get(), true), "TLS");
  if (!cr.tls_ca.empty())
    o.check(natsOptions_LoadCATrustedCertificates(o.get(), cr.tls_ca.c_str()), "the TLS CA file");
  if (cr.tls_cert.empty() != cr.tls_key.empty())
    throw std::invalid_argument("nats: --nats-tls-cert and --nats-tls-key go together");
  if (!cr.tls_cert.empty()) {
    require_private_key_file(cr.tls_key);
    o.check(natsOptions_LoadCertificatesChain(o.get(), cr.tls_cert.c_str(), cr.tls_key.c_str()),
            "the TLS certificate and key");
  }
}

void Connection::connect(const std::string& name, const Credentials& cr) {
  const std::string urls = urls_;  // (as given; only their redacted form is kept and shown)
  urls_ = redacted(urls);
  const ConnectOptions o(urls_);
  std::vector<std::string> list;
  for (std::size_t at = 0; at <= urls.size();) {
    const std::size_t comma = std::min(urls.find(',', at), urls.size());
    if (comma > at) list.push_back(urls.substr(at, comma - at));
    at = comma + 1;
  }
  std::vector<const char*> servers;
  for (const auto& u : list) servers.push_back(u.c_str());
  if (servers.empty()) throw std::runtime_error("nats: no server URL given");
  natsOptions* opts = o.get();
  o.check(natsOptions_SetServers(opts, servers.data(), int(servers.size())), "the server URL(s)");
  o.check(natsOptions_SetName(opts, name.c_str()), "name");
  o.check(natsOptions_SetMaxReconnect(opts, -1), "reconnect");
  o.check(natsOptions_SetReconnectWait(opts, 250), "reconnect wait");
  o.check(natsOptions_SetReconnectBufSize(opts, 8 << 20), "reconnect buffer");
  o.check(natsOptions_SetTimeout(opts, 2000), "timeout");
  // every subscription's messages delivered by one shared thread, not one thread each
  o.check(natsOptions_UseGlobalMessageDelivery(opts, true), "message delivery");
  o.check(natsOptions_SetDisconnectedCB(opts, &ConnectionEvents::disconnected, this), "callback");
  o.check(natsOptions_SetReconnectedCB(opts, &ConnectionEvents::reconnected, this), "callback");
  o.check(natsOptions_SetErrorHandler(opts, &ConnectionEvents::error, this), "callback");
  set_credentials(o, cr, urls);
  if (driven_) {
    o.check(natsOptions_SetEventLoop(opts, this, &LoopEvents::attach, &LoopEvents::read,
                                     &LoopEvents::write, &LoopEvents::detach),
            "event loop");
    // With an event loop, "as soon as possible" means: ask the loop for a write (the next
    // round's end) rather than kick libnats's flusher thread, which sleeps 1 ms and then asks
    // the same (a thread wake-up a round, and the millisecond)
    o.check(natsOptions_SetSendAsap(opts, true), "send asap");
  }
  const natsStatus s = natsConnection_Connect(&nc_, opts);
  if (s != NATS_OK) {
    const char* last = nats_GetLastError(nullptr);
    const std::string detail = last && *last ? std::string(last) : status_text(s);
    const bool auth = s == NATS_NOT_PERMITTED || detail.find("uthorization") != std::string::npos;
    throw std::runtime_error(
        "nats: cannot connect to " + urls_ + ": " + detail +
        (auth ? " (the server refused these credentials: --nats-nkey, --nats-creds, "
                "--nats-user-file; docs/nats.md, \"Who may do what\")"
              : s == NATS_SSL_ERROR ? " (TLS: --nats-tls-ca FILE names the servers' CA)"
                                    : " (is nats-server running there? docs/nats.md)"));
  }
}

Connection::~Connection() {
  if (!nc_) return;
  if (driven_)
    drain_writes(std::chrono::milliseconds(500));
  else
    (void)natsConnection_FlushTimeout(nc_, 500);
  natsConnection_Destroy(nc_);  // (closes: subscriptions and callbacks end here)
}

void Connection::wake_loop() noexcept {
  if (wake_fd_ < 0 || std::this_thread::get_id() == loop_thread_) return;
  const std::uint64_t one = 1;
  (void)!::write(wake_fd_, &one, sizeof one);
}

void Connection::process_read() noexcept {
  if (fd() >= 0) natsConnection_ProcessReadEvent(nc_);
}

void Connection::process_write() noexcept {
  if (fd() >= 0 && wants_write()) natsConnection_ProcessWriteEvent(nc_);
}

void Connection::drain_writes(std::chrono::milliseconds timeout) noexcept {
  const auto end = std::chrono::steady_clock::now() + timeout;
  while (wants_write() && fd() >= 0 && std::chrono::steady_clock::now() < end) {
    pollfd p{fd(), POLLOUT, 0};
    if (::poll(&p, 1, 10) > 0) process_write();
  }
}

bool Connection::publish(const std::string& subject, std::string_view bytes) noexcept {
  if (natsConnection_Publish(nc_, subject.c_str(), bytes.data(), int(bytes.size())) == NATS_OK)
    return true;
  publish_failures_.fetch_add(1, std::memory_order_relaxed);
  return false;
}

bool Connection::flush(std::chrono::milliseconds timeout) noexcept {
  return natsConnection_FlushTimeout(nc_, timeout.count()) == NATS_OK;
}

ConnectionCounters Connection::counters() const noexcept {
  ConnectionCounters c;
  c.disconnects = disconnects_.load(std::memory_order_relaxed);
  c.reconnects = reconnects_.load(std::memory_order_relaxed);
  c.publish_failures = publish_failures_.load(std::memory_order_relaxed);
  c.slow_consumer = slow_consumer_.load(std::memory_order_relaxed);
  return c;
}

// ---------------------------------------------------------------------------------------------
// The sender's side

namespace {

class NatsSink final : public Sink {
 public:
  NatsSink(const std::string& urls, const std::string& name, const Credentials& credentials)
      : conn_(urls, name, credentials),
        prefix_(std::string(kFramesPrefix) + sender_name(credentials) + ".") {}
  ~NatsSink() override { (void)conn_.flush(std::chrono::milliseconds(2000)); }
  bool send(std::string_view bytes) override {
    const std::string_view id = peek_stream_id(bytes);
    if (id.empty()) return false;
    subject_.assign(prefix_);
    append_token(subject_, id);
    return conn_.publish(subject_, bytes);
  }
  std::string describe() const override { return "nats " + conn_.urls(); }

 private:
  Connection conn_;
  std::string prefix_;  // kinespec.frames.<sender>.
  std::string subject_;
};

}  // namespace

std::unique_ptr<Sink> make_nats_sink(const std::string& urls, const std::string& name,
                                     const Credentials& credentials) {
  return std::make_unique<NatsSink>(urls, name, credentials);
}

// ---------------------------------------------------------------------------------------------
// FrameInput

FrameInput::FrameInput(Connection& conn, unsigned partitions) : conn_(conn), parts_(partitions) {
  if (!conn.driven()) throw std::invalid_argument("nats: a FrameInput needs a driven connection");
  if (partitions == 0 || partitions > 100000)
    throw std::invalid_argument("nats: the number of partitions must be 1..100000");
}

FrameInput::~FrameInput() {
  std::lock_guard lk(subs_mutex_);
  for (auto& p : parts_)
    if (p.sub) {
      natsSubscription_Unsubscribe(p.sub);
      natsSubscription_Destroy(p.sub);
      p.sub = nullptr;
    }
}

void FrameInput::own(unsigned p, std::int64_t until_ns) {
  Partition& part = parts_.at(p);
  part.until_ns.store(until_ns, std::memory_order_release);
  std::lock_guard lk(subs_mutex_);
  if (part.sub) return;
  const std::string subject = std::string(kPartitionPrefix) + std::to_string(p) + ".*.*";
  // Synchronous: the messages wait in the subscription until drain() takes them on the loop's
  // thread (no delivery thread, no wake-up a message).
  const natsStatus s = natsConnection_SubscribeSync(&part.sub, conn_.get(), subject.c_str());
  if (s != NATS_OK) {
    part.sub = nullptr;
    part.until_ns.store(0, std::memory_order_release);
    throw std::runtime_error("nats: cannot subscribe to " + subject + ": " + status_text(s));
  }
  // what may wait for drain() before the client drops (counted, logged): a stall of ~1 s of
  // 1000 performers at 120 Hz, a partition of 16 holding them all
  (void)natsSubscription_SetPendingLimits(part.sub, 1 << 20, 512 << 20);
}

void FrameInput::disown(unsigned p) {
  Partition& part = parts_.at(p);
  part.until_ns.store(0, std::memory_order_release);
  std::lock_guard lk(subs_mutex_);
  if (!part.sub) return;
  natsSubscription_Unsubscribe(part.sub);
  natsSubscription_Destroy(part.sub);
  part.sub = nullptr;
}

bool FrameInput::subscribed(unsigned p) {
  std::lock_guard lk(subs_mutex_);
  return p < parts_.size() && parts_[p].sub != nullptr;
}

bool FrameInput::owns(unsigned p) const noexcept {
  return p < parts_.size() && parts_[p].until_ns.load(std::memory_order_acquire) >= mono_ns();
}

std::size_t FrameInput::drain(
    const std::function<void(std::string_view, std::uint64_t, std::uint64_t)>& take) {
  const std::int64_t now = mono_ns();
  const std::uint64_t receive_ns = now_ns();
  std::size_t taken = 0;
  std::lock_guard lk(subs_mutex_);
  for (unsigned p = 0; p < parts_.size(); ++p) {
    Partition& part = parts_[p];
    if (!part.sub) continue;
    int pending = 0, bytes = 0;
    if (natsSubscription_GetPending(part.sub, &pending, &bytes) != NATS_OK) continue;
    const bool fenced = part.until_ns.load(std::memory_order_acquire) < now;
    for (int i = 0; i < pending; ++i) {
      natsMsg* m = nullptr;
      if (natsSubscription_NextMsg(&m, part.sub, 1) != NATS_OK) break;  // (there: no wait)
      const auto subject = parse_partition_subject(natsMsg_GetSubject(m));
      if (fenced) {
        fenced_.fetch_add(1, std::memory_order_relaxed);
      } else if (subject.partition != int(p) ||
                 partition_of_token(subject.token, unsigned(parts_.size())) != p) {
        // published on the partition subject itself, not mapped there: the stream may be
        // another node's (two nodes would analyse it at once)
        wrong_partition_.fetch_add(1, std::memory_order_relaxed);
      } else {
        take(std::string_view(natsMsg_GetData(m), std::size_t(natsMsg_GetDataLength(m))),
             receive_ns, sender_source(subject.sender));
        ++taken;
      }
      natsMsg_Destroy(m);
    }
  }
  return taken;
}

namespace {
class NatsInput final : public MessageInput {
 public:
  NatsInput(Connection& conn, FrameInput& in) : conn_(conn), in_(in) {}
  zmq::pollitem_t poll_item() override {
    const int fd = conn_.fd();
    return {nullptr, fd, short(fd < 0 ? 0 : ZMQ_POLLIN | (conn_.wants_write() ? ZMQ_POLLOUT : 0)),
            0};
  }
  void receive(short revents, const Take& take) override {
    if (revents & ZMQ_POLLOUT) conn_.process_write();
    if (revents & ZMQ_POLLIN) conn_.process_read();
    (void)in_.drain([&](std::string_view bytes, std::uint64_t t, std::uint64_t source) {
      take(bytes, t, source);
    });
  }
  void end_round() override { conn_.process_write(); }
  std::string describe() const override { return "nats " + conn_.urls(); }

 private:
  Connection& conn_;
  FrameInput& in_;
};
}  // namespace

std::unique_ptr<MessageInput> make_frame_input(Connection& conn, FrameInput& in) {
  return std::make_unique<NatsInput>(conn, in);
}

// ---------------------------------------------------------------------------------------------
// UpdateReader

namespace {
constexpr std::size_t kReaderQueue = 100000;
}

struct ReaderEvents {
  static void message(natsConnection*, natsSubscription*, natsMsg* m, void* self) {
    auto& r = *static_cast<UpdateReader*>(self);
    const std::string_view subject = natsMsg_GetSubject(m);
    {
      std::lock_guard lk(r.mutex_);
      if (r.size_ == kReaderQueue) {
        r.dropped_.fetch_add(1, std::memory_order_relaxed);
      } else {
        auto& [topic, body] = r.queue_[(r.head_ + r.size_) % kReaderQueue];
        if (subject.substr(0, kUpdatesPrefix.size()) == kUpdatesPrefix)
          topic = "f/" + stream_of_token(subject.substr(kUpdatesPrefix.size()));
        else
          topic = "status";
        body.assign(natsMsg_GetData(m), std::size_t(natsMsg_GetDataLength(m)));
        ++r.size_;
      }
    }
    r.arrived_.notify_one();
    natsMsg_Destroy(m);
  }
  static void complete(void* self) {
    auto& r = *static_cast<UpdateReader*>(self);
    std::lock_guard lk(r.mutex_);
    --r.live_subs_;
    r.arrived_.notify_all();
  }
};

UpdateReader::UpdateReader(Connection& conn) : queue_(kReaderQueue) {
  for (const std::string& subject :
       {std::string(kUpdatesPrefix) + "*", std::string(kStatusPrefix) + "*"}) {
    natsSubscription* sub = nullptr;
    const natsStatus s =
        natsConnection_Subscribe(&sub, conn.get(), subject.c_str(), &ReaderEvents::message, this);
    if (s != NATS_OK) {
      close();
      throw std::runtime_error("nats: cannot subscribe to " + subject + ": " + status_text(s));
    }
    {
      std::lock_guard lk(mutex_);
      ++live_subs_;
    }
    (void)natsSubscription_SetOnCompleteCB(sub, &ReaderEvents::complete, this);
    subs_.push_back(sub);
  }
}

UpdateReader::~UpdateReader() { close(); }

void UpdateReader::close() noexcept {
  for (auto* sub : subs_) {
    natsSubscription_Unsubscribe(sub);
    natsSubscription_Destroy(sub);
  }
  subs_.clear();
  std::unique_lock lk(mutex_);
  arrived_.wait_for(lk, std::chrono::seconds(5), [&] { return live_subs_ == 0; });
}

bool UpdateReader::next(std::string& topic, std::string& body, std::chrono::milliseconds timeout) {
  std::unique_lock lk(mutex_);
  if (!arrived_.wait_for(lk, timeout, [&] { return size_ > 0; })) return false;
  auto& [t, b] = queue_[head_];
  topic.swap(t);
  body.swap(b);
  head_ = (head_ + 1) % kReaderQueue;
  --size_;
  return true;
}

// ---------------------------------------------------------------------------------------------
// UpdatePublisher

UpdatePublisher::UpdatePublisher(Connection& conn, const std::string& node_name)
    : conn_(conn), status_subject_(std::string(kStatusPrefix) + subject_token(node_name)) {}

void UpdatePublisher::send(std::string_view topic, std::string_view body) noexcept {
  if (topic.substr(0, 2) == "f/") {
    subject_.assign(kUpdatesPrefix);
    append_token(subject_, topic.substr(2));
    (void)conn_.publish(subject_, body);
  } else {
    (void)conn_.publish(status_subject_, body);
  }
}

// ---------------------------------------------------------------------------------------------
// PartitionLeases

namespace {

std::string lease_key(unsigned p) { return "part." + std::to_string(p); }

/// The live nodes: the `node.` keys of the bucket (expired ones are gone), 0 if unknown.
unsigned count_live_nodes(kvStore* kv) {
  kvKeysList keys{};
  kvWatchOptions o;
  kvWatchOptions_Init(&o);
  o.Timeout = 1000;
  if (kvStore_Keys(&keys, kv, &o) != NATS_OK) return 0;
  // (a key written while the list is read comes twice: the list is the bucket's messages)
  std::set<std::string_view> nodes;
  for (int i = 0; i < keys.Count; ++i)
    if (std::string_view(keys.Keys[i]).substr(0, 5) == "node.") nodes.insert(keys.Keys[i]);
  const auto n = unsigned(nodes.size());
  kvKeysList_Destroy(&keys);
  return n;
}

}  // namespace

PartitionLeases::PartitionLeases(Connection& conn, FrameInput& input, LeaseConfig config)
    : conn_(conn),
      input_(input),
      config_(std::move(config)),
      revision_(input.partitions(), 0),
      start_(unsigned(std::hash<std::string>{}(config_.node_name) % input.partitions())) {
  if (!(config_.ttl_s >= 0.5 && config_.ttl_s <= 3600))
    throw std::invalid_argument("nats: the lease TTL must be 0.5..3600 s");
  const std::string where = "nats " + conn.urls() + ", bucket " + config_.bucket;
  // Each request waits at most a quarter of the TTL: a renewal that cannot be answered in time
  // is of no use, and the next round (or the next partition's) should not wait behind it
  // (the default, 5 s, while a cluster elects a new JetStream leader, held every lease back)
  jsOptions jo;
  jsOptions_Init(&jo);
  jo.Wait = std::max<std::int64_t>(250, std::llround(config_.ttl_s * 250));
  if (natsConnection_JetStream(&js_, conn.get(), &jo) != NATS_OK)
    throw std::runtime_error(where + ": no JetStream context");
  // A cluster that has just started elects its JetStream leader first: try for a while.
  natsStatus s = NATS_OK;
  const auto give_up = std::chrono::steady_clock::now() + std::chrono::seconds(10);
  do {
    s = natsStatus(open_bucket());
    if (s == NATS_OK) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(250));
  } while (std::chrono::steady_clock::now() < give_up);
  if (s != NATS_OK) {
    const char* last = nats_GetLastError(nullptr);
    const std::string why = last && *last ? last : natsStatus_GetText(s);
    jsCtx_Destroy(js_);
    const bool no_js = s == NATS_NO_RESPONDERS || s == NATS_TIMEOUT;
    throw std::runtime_error(where + ": cannot open or create the lease bucket: " + why +
                             (no_js ? " (is JetStream enabled in the server's configuration? "
                                      "docs/nats/*.conf; or give --nats-own)"
                                    : ""));
  }
  kvStatus* st = nullptr;
  if (kvStore_Status(&st, leases_) == NATS_OK) {
    const double bucket_ttl_s = double(kvStatus_TTL(st)) / 1e9;
    kvStatus_Destroy(st);
    if (std::abs(bucket_ttl_s - config_.ttl_s) > 1e-3) {
      kvStore_Destroy(leases_);
      jsCtx_Destroy(js_);
      throw std::runtime_error(where + " has a lease TTL of " + std::to_string(bucket_ttl_s) +
                               " s, not the " + std::to_string(config_.ttl_s) +
                               " s of --lease-ttl-s: every node of a NATS takes the same");
    }
  }
  bucket_created_ = bucket_creation_time();
  seen_reconnects_ = conn_.counters().reconnects;
  thread_ = std::thread([this] { run(); });
}

std::int64_t PartitionLeases::bucket_creation_time() {
  jsStreamInfo* si = nullptr;
  const std::string stream = "KV_" + config_.bucket;
  if (js_GetStreamInfo(&si, js_, stream.c_str(), nullptr, nullptr) != NATS_OK) return 0;
  const std::int64_t t = si->Created;
  jsStreamInfo_Destroy(si);
  return t;
}

int PartitionLeases::open_bucket() {
  if (js_KeyValue(&leases_, js_, config_.bucket.c_str()) == NATS_OK) return NATS_OK;
  kvConfig kc;
  kvConfig_Init(&kc);
  kc.Bucket = config_.bucket.c_str();
  kc.Description = "kinespec partition leases (docs/nats.md)";
  kc.History = 1;
  kc.TTL = std::int64_t(std::llround(config_.ttl_s * 1e9));  // ns
  kc.StorageType = js_MemoryStorage;
  kc.Replicas = config_.replicas;
  return js_CreateKeyValue(&leases_, js_, &kc);  // (two nodes at once: the same bucket)
}

PartitionLeases::~PartitionLeases() {
  stop_.store(true);
  {
    std::lock_guard lk(wake_mutex_);
    wake_.notify_all();
  }
  thread_.join();
  // Deleted, a lease is taken by the others at once. With no server to answer, each delete
  // waited its Wait (17 held a stop 9 s); then, and after 1 s of deletes, the rest lapse in a TTL.
  const bool connected = natsConnection_Status(conn_.get()) == NATS_CONN_STATUS_CONNECTED;
  const auto give_up = std::chrono::steady_clock::now() + std::chrono::seconds(1);
  unsigned lapse = 0;
  for (unsigned p = 0; p < revision_.size(); ++p) {
    if (!revision_[p]) continue;
    const bool tell = connected && std::chrono::steady_clock::now() < give_up;
    let_go(p, tell);
    lapse += !tell;
  }
  const std::string me = "node." + config_.node_name;
  if (leases_ && connected && std::chrono::steady_clock::now() < give_up)
    (void)kvStore_Delete(leases_, me.c_str());
  if (lapse)
    log(LogLevel::info, "nats leases: " + config_.node_name + " leaves " + std::to_string(lapse) +
                            " lease(s) to lapse in " + seconds_text(config_.ttl_s) +
                            " s (no server answers: " + conn_.urls() + ")");
  kvStore_Destroy(leases_);
  jsCtx_Destroy(js_);
}

void PartitionLeases::run() {
  const auto period = std::chrono::duration<double>(config_.ttl_s / 4);
  std::unique_lock lk(wake_mutex_);
  while (!stop_.load()) {
    lk.unlock();
    try {
      round();
    } catch (const std::exception& e) {
      log(LogLevel::warn, std::string("nats leases: ") + e.what());
    }
    lk.lock();
    wake_.wait_for(lk, period, [&] { return stop_.load(); });
  }
}

void PartitionLeases::lost_bucket(int status) {
  if (!unreachable_)
    log(LogLevel::warn, "nats leases: " + config_.node_name + " cannot write to the lease bucket " +
                            config_.bucket + " (" + status_text(natsStatus(status)) +
                            "): no partition is renewed or taken until it answers, and those "
                            "held stop at their fences");
  unreachable_ = true;
  // Gone (a server that restarted without it: the shipped ones keep it in memory; or a client
  // deleted it) rather than out of reach: made again, so the nodes go on.
  kvStore* kv = nullptr;
  const natsStatus s = js_KeyValue(&kv, js_, config_.bucket.c_str());
  if (s == NATS_OK) {
    kvStore_Destroy(kv);
    return;
  }
  if (s != NATS_NOT_FOUND) return;  // (out of reach: tried again next round)
  kvStore_Destroy(leases_);
  leases_ = nullptr;
  if (open_bucket() != NATS_OK) return;
  unreachable_ = false;  // (made here: a new one for sure)
  bucket_made_anew(mono_ns());
  bucket_created_ = bucket_creation_time();
  log(LogLevel::warn, "nats leases: the lease bucket " + config_.bucket +
                          " was gone (a server restarted without it, or a client deleted it): " +
                          config_.node_name + " made it again");
}

void PartitionLeases::bucket_made_anew(std::int64_t asked_ns) {
  // Every fence set from the bucket before ended less than a TTL after its last write, which
  // came before the new bucket: a partition taken a TTL from now is analysed by no one else.
  hold_until_ = asked_ns + std::int64_t(config_.ttl_s * 1e9);
  last_revision_ = 0;  // (the new bucket's revisions)
  for (unsigned p = 0; p < revision_.size(); ++p)
    if (revision_[p]) {
      revision_[p] = 0;  // (its fence runs out by itself; nobody takes it before)
      held_.fetch_sub(1);
    }
  log(LogLevel::warn, "nats leases: the lease bucket " + config_.bucket +
                          " is a new one (its revisions started again): " + config_.node_name +
                          " takes partitions again after the lease TTL (" +
                          seconds_text(config_.ttl_s) + " s), so that none is analysed twice");
}

void PartitionLeases::round() {
  const std::int64_t asked = mono_ns();
  const std::string me = "node." + config_.node_name;
  std::uint64_t rev = 0;
  const natsStatus put =
      leases_ ? kvStore_PutString(&rev, leases_, me.c_str(), "") : NATS_NOT_FOUND;
  if (put != NATS_OK) return lost_bucket(put);
  // After an outage or a reconnect, the bucket may be another one: its creation time tells
  // (a bucket's revisions also grow for as long as it lives, and start at 1 in a new one).
  const std::uint64_t reconnects = conn_.counters().reconnects;
  const bool look = unreachable_ || reconnects != seen_reconnects_;
  if (unreachable_)
    log(LogLevel::info, "nats leases: " + config_.node_name + " reaches the lease bucket again");
  unreachable_ = false;
  seen_reconnects_ = reconnects;
  std::int64_t created = bucket_created_;
  if (look) created = bucket_creation_time();
  if (rev <= last_revision_ || (created && created != bucket_created_)) bucket_made_anew(asked);
  if (created) bucket_created_ = created;
  last_revision_ = rev;
  renew(asked);
  const unsigned live = std::max(1u, count_live_nodes(leases_));
  live_.store(live);
  const unsigned parts = input_.partitions();
  const unsigned share = (parts + live - 1) / live;
  for (unsigned p = 0; p < parts; ++p)  // a partition let run out (a new bucket): unsubscribed
    if (!revision_[p] && input_.subscribed(p) && !input_.owns(p)) input_.disown(p);
  if (asked < hold_until_) return;
  take_free(share, asked);
  // Holding more than a share (a node joined): let the last ones go, from the end of our walk.
  for (unsigned k = parts; k-- > 0 && held_.load() > share;) {
    const unsigned p = (start_ + k) % parts;
    if (!revision_[p]) continue;
    let_go(p);
    log(LogLevel::info, "nats leases: " + config_.node_name + " lets partition " +
                            std::to_string(p) + " go (" + std::to_string(live) +
                            " nodes: a share is " + std::to_string(share) + ")");
  }
}

std::int64_t PartitionLeases::fence(std::int64_t asked_ns) const {
  // The lease expires TTL after the server stored the write, which was after `asked_ns`.
  return asked_ns + std::int64_t(config_.ttl_s * 0.9e9);
}

std::uint64_t PartitionLeases::revision_if_ours(unsigned p) {
  kvEntry* e = nullptr;
  if (kvStore_Get(&e, leases_, lease_key(p).c_str()) != NATS_OK) return 0;
  const bool ours = kvEntry_ValueString(e) == config_.node_name;
  const std::uint64_t rev = kvEntry_Revision(e);
  kvEntry_Destroy(e);
  return ours ? rev : 0;
}

void PartitionLeases::renew(std::int64_t asked_ns) {
  for (unsigned p = 0; p < revision_.size(); ++p) {
    if (!revision_[p]) continue;
    std::uint64_t rev = 0;
    natsStatus s = kvStore_UpdateString(&rev, leases_, lease_key(p).c_str(),
                                        config_.node_name.c_str(), revision_[p]);
    if (s == NATS_ERR) {
      // The revision moved. A renewal whose answer timed out may have been written all the
      // same: then the lease is still ours, at the revision it wrote.
      if (const std::uint64_t mine = revision_if_ours(p)) {
        revision_[p] = mine;
        s = kvStore_UpdateString(&rev, leases_, lease_key(p).c_str(), config_.node_name.c_str(),
                                 mine);
      }
    }
    if (s == NATS_OK) {
      revision_[p] = rev;
      last_revision_ = std::max(last_revision_, rev);
      input_.own(p, fence(asked_ns));
    } else if (s == NATS_ERR) {  // another node holds it
      log(LogLevel::warn, "nats leases: " + config_.node_name + " lets partition " +
                              std::to_string(p) + " go: another node holds it now");
      input_.disown(p);
      revision_[p] = 0;
      held_.fetch_sub(1);
    }
    // (a timeout: the fence set at the last renewal lapses by itself)
  }
}

void PartitionLeases::take_free(unsigned share, std::int64_t asked_ns) {
  const unsigned parts = input_.partitions();
  for (unsigned k = 0; k < parts && held_.load() < share; ++k) {
    const unsigned p = (start_ + k) % parts;
    if (revision_[p]) continue;
    std::uint64_t rev = 0;
    if (kvStore_CreateString(&rev, leases_, lease_key(p).c_str(), config_.node_name.c_str()) !=
        NATS_OK) {
      // held by another, or by us: a create whose answer timed out (renewed next round, the
      // fence then set from that renewal)
      if (const std::uint64_t mine = revision_if_ours(p)) {
        revision_[p] = mine;
        held_.fetch_add(1);
      }
      continue;
    }
    revision_[p] = rev;
    last_revision_ = std::max(last_revision_, rev);
    held_.fetch_add(1);
    input_.own(p, fence(asked_ns));
    log(LogLevel::info,
        "nats leases: " + config_.node_name + " takes partition " + std::to_string(p));
  }
}

void PartitionLeases::let_go(unsigned p, bool tell_server) {
  input_.disown(p);  // fenced first: nothing of it is analysed from here on
  if (tell_server) (void)kvStore_Delete(leases_, lease_key(p).c_str());
  revision_[p] = 0;
  held_.fetch_sub(1);
}

}  // namespace kinespec::stream::nats
