#include "curve.hpp"

#include <cstring>
#include <fstream>
#include <set>
#include <stdexcept>
#include <zmq_addon.hpp>

#include "datagram_keys.hpp"
#include "log.hpp"

namespace kinespec::stream {
namespace {

/// A key line's key: its first word; "" for a blank line or a comment (a line starting with
/// '#': Z85 itself uses '#', so a comment cannot follow a key on its line, a name can).
std::string key_word(const std::string& line) {
  std::size_t b = 0;
  while (b < line.size() && std::isspace(static_cast<unsigned char>(line[b]))) ++b;
  if (b == line.size() || line[b] == '#') return {};
  std::size_t e = b;
  while (e < line.size() && !std::isspace(static_cast<unsigned char>(line[e]))) ++e;
  return line.substr(b, e - b);
}

bool is_z85_key(const std::string& k) {
  std::uint8_t raw[32];
  return k.size() == 40 && zmq_z85_decode(raw, k.c_str()) != nullptr;
}

/// Every key of a key file (secret or public: the field is named for the allow-list's use) with
/// the FILE:LINE it is on.
std::vector<AllowedKey> read_keys(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path + ": cannot open the key file");
  std::vector<AllowedKey> out;
  std::string line;
  for (int no = 1; std::getline(in, line); ++no) {
    const std::string k = key_word(line);
    if (k.empty()) continue;
    const std::string where = path + ":" + std::to_string(no);
    if (!is_z85_key(k))
      throw std::runtime_error(where +
                               ": not a CURVE key (40 Z85 characters, kinespec keygen --curve)");
    out.push_back({k, where});
  }
  if (out.empty()) throw std::runtime_error(path + ": no key in the file");
  return out;
}

/// The one key of a key file: the first line that is not empty or a comment.
std::string read_z85(const std::string& path) { return read_keys(path).front().public_key; }

}  // namespace

CurveKeyPair load_curve_secret(const std::string& path) {
  require_private_key_file(path);
  CurveKeyPair k;
  k.secret_key = read_z85(path);
  char pub[41];
  if (zmq_curve_public(pub, k.secret_key.c_str()) != 0)
    throw std::runtime_error(path + ": libzmq cannot derive the public key (built without CURVE?)");
  k.public_key = pub;
  return k;
}

std::string load_curve_public(const std::string& path) { return read_z85(path); }

std::vector<AllowedKey> load_curve_allow(const std::vector<std::string>& files) {
  std::vector<AllowedKey> out;
  for (const auto& path : files) {
    auto keys = read_keys(path);
    out.insert(out.end(), keys.begin(), keys.end());
  }
  if (out.empty()) throw std::runtime_error("the CURVE allow-list has no key");
  return out;
}

void make_curve_server(zmq::socket_t& s, const CurveKeyPair& mine) {
  s.set(zmq::sockopt::curve_server, true);
  s.set(zmq::sockopt::curve_secretkey, mine.secret_key);
  s.set(zmq::sockopt::zap_domain, "kinespec");
}

CurveClient CurveClient::load(const std::string& server_pub_file, const std::string& key_file) {
  return {load_curve_secret(key_file), load_curve_public(server_pub_file)};
}

void make_curve_client(zmq::socket_t& s, const CurveClient& c) {
  if (!c.enabled()) return;
  s.set(zmq::sockopt::curve_serverkey, c.server_public);
  s.set(zmq::sockopt::curve_publickey, c.mine.public_key);
  s.set(zmq::sockopt::curve_secretkey, c.mine.secret_key);
}

ZapAllowList::ZapAllowList(zmq::context_t& ctx, std::vector<AllowedKey> allowed)
    : ctx_(ctx), allowed_(std::move(allowed)) {
  for (auto& k : allowed_) {
    std::uint8_t raw[32];
    (void)zmq_z85_decode(raw, k.public_key.c_str());
    k.public_key.assign(reinterpret_cast<const char*>(raw), 32);
  }
  // Bound here, before any CURVE server of the context binds: libzmq lets every client with
  // the server's key in while no handler is bound.
  auto rep = std::make_shared<zmq::socket_t>(ctx, zmq::socket_type::rep);
  rep->set(zmq::sockopt::linger, 0);
  rep->bind("inproc://zeromq.zap.01");
  thread_ = std::thread([this, rep] { serve(*rep); });
}

ZapAllowList::~ZapAllowList() {
  stop_ = true;
  thread_.join();
}

void ZapAllowList::watch(zmq::socket_t& sock, const std::string& name) {
  static std::atomic<int> n{0};
  const std::string endpoint = "inproc://kinespec-curve-monitor-" + std::to_string(++n);
  // A client without CURVE fails the greeting: seen here as a protocol error (mechanism
  // mismatch) or, when the client noticed first and closed, as a handshake failed without
  // detail (a broken pipe). Refusals by key are the ZAP handler's (an AUTH failure here).
  if (zmq_socket_monitor(
          sock.handle(), endpoint.c_str(),
          ZMQ_EVENT_HANDSHAKE_FAILED_PROTOCOL | ZMQ_EVENT_HANDSHAKE_FAILED_NO_DETAIL) != 0)
    throw std::runtime_error("cannot watch " + name + "'s handshakes: " + zmq_strerror(errno));
  // Connected here, at once: an event sent before the monitor has a peer is lost (and a client
  // refused for its mechanism does not try again soon). The handler's thread reads it from its
  // next poll on (a socket may change threads with a memory barrier between: the mutex).
  zmq::socket_t monitor(ctx_, zmq::socket_type::pair);
  monitor.connect(endpoint);
  const std::lock_guard lock(watch_mutex_);
  to_watch_.push_back({std::move(monitor), name});
}

void ZapAllowList::serve(zmq::socket_t& rep) {
  std::set<std::string> logged;         // clients (address and key) whose refusal was logged
  std::vector<zmq::socket_t> monitors;  // after the REP in `items`, in the order of `names`
  std::vector<std::string> names;
  std::vector<zmq::pollitem_t> items{{rep.handle(), 0, ZMQ_POLLIN, 0}};
  while (!stop_.load()) {
    {
      std::lock_guard lock(watch_mutex_);
      for (auto& w : to_watch_) {
        monitors.push_back(std::move(w.monitor));
        names.push_back(std::move(w.name));
        items.push_back({monitors.back().handle(), 0, ZMQ_POLLIN, 0});
      }
      to_watch_.clear();
    }
    if (zmq::poll(items, std::chrono::milliseconds(100)) <= 0) continue;
    for (std::size_t m = 0; m < monitors.size(); ++m) {
      if (!(items[m + 1].revents & ZMQ_POLLIN)) continue;
      // a monitor event: u16 event, u32 value; then the endpoint
      std::vector<zmq::message_t> ev;
      if (!zmq::recv_multipart(monitors[m], std::back_inserter(ev), zmq::recv_flags::dontwait) ||
          ev[0].size() != 6)
        continue;
      ++refused_;
      if (logged.size() < 1000 && logged.insert(names[m]).second)
        log(LogLevel::warn, "refused a ZeroMQ client on " + names[m] +
                                ": its handshake failed (it does not use CURVE, or it left "
                                "before the handshake ended; further refusals on it are only "
                                "counted; libzmq does not say the client's address)");
    }
    if (!(items[0].revents & ZMQ_POLLIN)) continue;
    std::vector<zmq::message_t> req;
    if (!zmq::recv_multipart(rep, std::back_inserter(req), zmq::recv_flags::dontwait)) continue;
    // RFC 27: version, request id, domain, address, identity, mechanism, credentials...
    if (req.size() < 6) continue;  // not a ZAP request: nothing sensible to answer
    const std::string address = req[3].to_string();
    const bool curve = req[5].to_string_view() == "CURVE" && req.size() >= 7 && req[6].size() == 32;
    const AllowedKey* who = nullptr;
    if (curve)
      for (const auto& k : allowed_)
        if (req[6].to_string_view() == k.public_key) who = &k;
    if (who)
      ++accepted_;
    else
      ++refused_;
    if (!who) {
      char z85[41] = "";
      if (curve) (void)zmq_z85_encode(z85, static_cast<const std::uint8_t*>(req[6].data()), 32);
      if (logged.size() < 1000 && logged.insert(address + z85).second)
        log(LogLevel::warn,
            "refused a ZeroMQ client from " + address +
                (curve ? " with CURVE key " + std::string(z85) + ", which is not on the allow-list"
                       : ": it does not use CURVE") +
                " (further refusals of this client are only counted)");
    }
    std::array<zmq::const_buffer, 6> reply{
        zmq::buffer(std::string_view("1.0")),
        zmq::buffer(req[1].data(), req[1].size()),
        zmq::buffer(std::string_view(who ? "200" : "400")),
        zmq::buffer(std::string_view(who ? "OK" : "not allowed")),
        zmq::buffer(who ? std::string_view(who->where) : std::string_view()),
        zmq::buffer(std::string_view())};
    (void)zmq::send_multipart(rep, reply);
  }
}

bool is_local_endpoint(const std::string& e) {
  if (e.rfind("ipc://", 0) == 0 || e.rfind("inproc://", 0) == 0) return true;
  std::string host = e.rfind("tcp://", 0) == 0 ? e.substr(6) : e;
  if (host.rfind("[::1]", 0) == 0) return true;
  host = host.substr(0, host.rfind(':'));
  return host == "localhost" || host.rfind("127.", 0) == 0;
}

}  // namespace kinespec::stream
