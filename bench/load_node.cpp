// Load tool for the live node. Starts `kinespec node` as a child process, streams N simulated
// performers at R Hz over loopback UDP into it (frames of a real CMU clip, each performer at its
// own offset), and subscribes to the node's updates, measuring send-to-receive latency (the
// frame's capture stamp, set as it is sent, to the moment the subscriber has the update) and
// losses. Prints one line of figures per run.
//
//   build/bench/load_node --kinespec build/tools/kinespec [--performers N] [--rate-hz R]
//                         [--seconds S] [--hop H] [--coalesce-us U] [--max-delay-us U]
//                         [--publish-hz R] [--burst] [--nats [--nats-tls]]
//                         [--search]
// --nats: the same load through a nats-server the tool starts (docs/nats/single.conf, in a folder
// of its own with `kinespec keygen --nats` keys: every client signs in with its role's NKey);
// --nats-tls: and TLS on the clients' port (scripts/nats_tls.sh, its private CA).
// --search doubles, then bisects N to find the largest N with zero loss and p99 < 2 ms.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cctype>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <map>
#include <memory>
#include <sstream>
#include <string>
#include <thread>
#include <vector>
#include <zmq.hpp>

#include "mocap/feature_input.hpp"
#include "learn/model.hpp"
#include "stream/nats.hpp"
#include "stream/replay.hpp"
#include "stream/transport.hpp"
#include "stream/update_source.hpp"
#include "stream/wire.hpp"

namespace ks = kinespec::stream;
namespace kl = kinespec::learn;
namespace km = kinespec::mocap;
namespace wire = kinespec::wire;

namespace {

struct Options {
  std::string kinespec = "build/tools/kinespec";
  int performers = 500;
  double rate = 120;
  double seconds = 10;
  int hop = 1;
  bool search = false;
  std::string coalesce_us = "200";  // node --coalesce-us
  std::string threads = "2";        // node --threads
  std::string max_delay_us;         // node --max-delay-us (empty: the node's default)
  std::string publish_hz;           // node --publish-hz (empty: every update)
  std::string slow_file;            // --slow FILE: every update over 2 ms, for a timeline
  std::string udp_key;     // --udp-key FILE: the node checks, the load tool signs every datagram
  bool dashboard = false;  // --dashboard: a kinespec dashboard (HTTP + OSC) follows the node too
  bool burst =
      false;  // all performers' frames at the same instant instead of spread over the period
  // --swap-models A.json,B.json: the node runs with --control, and 10 times during the run the
  // load tool sends it the next of these models (kinespec model load)
  std::vector<std::string> swap_models;
  // --nats: frames, updates and status through a nats-server this tool starts (docs/nats/
  // single.conf on a free port, authorization on: the node, the senders and the subscriber each
  // with their role's key): the load sends with libnats, the node runs --nats (leases), the
  // subscriber reads kinespec.f.* and kinespec.status.*; --nats-tls: over TLS too
  bool nats = false, nats_tls = false;
  std::string nats_dir;  // the configuration and keys (made at start)
};

struct Result {
  int performers = 0;
  std::uint64_t sent = 0, node_in = 0, updates = 0, expected = 0, node_drops = 0;
  double p50 = 0, p90 = 0, p99 = 0, max = 0;
  double node_cpu_s = 0, wall_s = 0, dashboard_cpu_s = -1;
  double tool_cpu_s = 0;     // the load tool's own (sender and subscriber threads), same interval
  double server_cpu_s = -1;  // --nats: the nats-server's, same interval
  double sender_late_max_us = 0;         // the load tool's own worst wake-up delay
  std::uint64_t sender_late_groups = 0;  // sends that started more than 1 ms late
  double node_max_round_us = 0;          // the node's longest processing round (its status)
  int statuses = 0, colocated = 0;       // the node's statuses in the measured interval; on one CPU
  double warmup_max_us = 0;              // worst latency in the first 2 s (not in the percentiles)
  // where the latency goes, p50 / p99 (us): send -> node receive (socket queue, node busy),
  // node receive -> publish (processing, coalescing), publish -> subscriber (ZeroMQ, TCP, reader)
  double in_p50 = 0, in_p99 = 0, proc_p50 = 0, proc_p99 = 0, out_p50 = 0, out_p99 = 0;
  int swaps_ok = 0, swaps_failed = 0;  // --swap-models: the node's answers
  std::uint64_t ended = 0;             // streams that ended during the run (restarts, timeouts)
  std::map<std::string, std::uint64_t> by_model;  // updates per model id
  bool ok() const {
    return updates == expected && node_drops == 0 && node_in == sent && p99 < 2000;
  }
};

// Envelope{frame = 2: SkeletonFrame{1 stream_id, 2 session (in head), 3 sequence, 4 capture
// time, 5 positions, 6 root orientation (in tail)}}.
void encode_frame(std::string& out, const std::string& head, std::uint64_t seq, std::uint64_t t_ns,
                  const std::string& tail) {
  std::string mid;
  mid.reserve(24);
  mid.push_back(char(0x18));
  ks::append_varint(mid, seq);
  mid.push_back(char(0x20));
  ks::append_varint(mid, t_ns);
  out.clear();
  out.push_back(char(0x12));
  ks::append_varint(out, head.size() + mid.size() + tail.size());
  out += head;
  out += mid;
  out += tail;
}

int free_port(int type) {
  int fd = ::socket(AF_INET, type, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a);
  socklen_t len = sizeof a;
  ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len);
  ::close(fd);
  return ntohs(a.sin_port);
}

double cpu_seconds(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/stat");
  std::string s((std::istreambuf_iterator<char>(in)), {});
  std::istringstream is(s.substr(s.rfind(')') + 2));
  std::string f;
  std::vector<std::string> v;
  while (is >> f) v.push_back(f);
  // fields after the name: state(3) ... utime(14) stime(15) -> indices 11, 12
  return (std::stod(v.at(11)) + std::stod(v.at(12))) / double(::sysconf(_SC_CLK_TCK));
}

// This process's CPU (every thread): the load tool's share of the 2 cores.
double own_cpu_seconds() {
  rusage u{};
  ::getrusage(RUSAGE_SELF, &u);
  return double(u.ru_utime.tv_sec + u.ru_stime.tv_sec) +
         1e-6 * double(u.ru_utime.tv_usec + u.ru_stime.tv_usec);
}

/// nats-server -c CONF on a free loopback port (its JetStream in a fresh folder); waits until
/// it takes connections.
/// The shipped configurations in a folder of the tool's with keys of `kinespec keygen --nats`
/// (and the certificates of scripts/nats_tls.sh, TLS switched on, with --nats-tls).
void prepare_nats(Options& o) {
  o.nats_dir = "/tmp/load_node_nats_keys_" + std::to_string(::getpid());
  const std::string mk = "rm -rf " + o.nats_dir + " && mkdir -p " + o.nats_dir + " && cp " +
                         KINESPEC_NATS_DIR + "/*.conf " + o.nats_dir + " && " + o.kinespec +
                         " keygen --nats " + o.nats_dir + " 2>/dev/null";
  if (std::system(mk.c_str()) != 0) {
    std::fprintf(stderr, "load_node: cannot make the NATS keys (%s)\n", mk.c_str());
    std::exit(1);
  }
  if (!o.nats_tls) return;
  const std::string tls = std::string(KINESPEC_NATS_TLS_SCRIPT) + " " + o.nats_dir +
                          " 127.0.0.1 2>/dev/null && sed -i 's/^# include \"tls.conf\"/include "
                          "\"tls.conf\"/' " + o.nats_dir + "/single.conf";
  if (std::system(tls.c_str()) != 0) {
    std::fprintf(stderr, "load_node: cannot make the TLS certificates (%s)\n", tls.c_str());
    std::exit(1);
  }
}

ks::nats::Credentials nats_credentials(const Options& o, const char* role) {
  ks::nats::Credentials c;
  c.nkey_file = o.nats_dir + "/" + role + ".nk";
  if (o.nats_tls) c.tls_ca = o.nats_dir + "/ca.pem";
  return c;
}

pid_t start_nats_server(const Options& o, std::string& url) {
  const int port = free_port(SOCK_STREAM);
  url = std::string(o.nats_tls ? "tls" : "nats") + "://127.0.0.1:" + std::to_string(port);
  const std::string conf = o.nats_dir + "/single.conf";
  static std::string store;
  store = "/tmp/load_node_nats_" + std::to_string(::getpid());
  const pid_t pid = ::fork();
  if (pid == 0) {
    const std::string p = std::to_string(port);
    ::execlp("nats-server", "nats-server", "-c", conf.c_str(), "-p", p.c_str(), "-sd",
             store.c_str(), "-l", "/dev/null", nullptr);
    std::perror("exec nats-server");
    std::_Exit(127);
  }
  for (int i = 0; i < 100; ++i) {
    try {
      ks::nats::Connection probe(url, "load_node probe", nats_credentials(o, "reader"));
      return pid;
    } catch (const std::exception&) {
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
  }
  std::fprintf(stderr, "load_node: nats-server did not start on %s\n", url.c_str());
  std::exit(1);
}

/// The node this run measures, and with --nats its server, with --dashboard a dashboard.
struct Processes {
  pid_t server = -1, node = -1, dash = -1;
  std::string nats_url;  // --nats
  int udp_port = 0;
  std::string udp, pub, control;
};

/// fork + exec of args[0] with args; `what` names it if exec fails.
pid_t spawn(const std::vector<std::string>& args, const char* what) {
  std::vector<char*> argv;
  for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  const pid_t pid = ::fork();
  if (pid == 0) {
    ::execv(argv[0], argv.data());
    std::perror(what);  // the child never returns
    std::_Exit(127);
  }
  return pid;
}

std::vector<std::string> node_arguments(const Options& o, const Processes& p) {
  std::vector<std::string> a{o.kinespec,      "node",         "--hop",     std::to_string(o.hop),
                             "--log-level",   "warn",         "--max-streams", "100000",
                             "--pub-hwm",     "1000000",      "--coalesce-us", o.coalesce_us,
                             "--threads",     o.threads};
  const auto node_keys = nats_credentials(o, "node");
  if (o.nats)
    a.insert(a.end(), {"--nats", p.nats_url, "--nats-nkey", node_keys.nkey_file});
  else
    a.insert(a.end(), {"--udp", p.udp, "--pub", p.pub});
  if (o.nats_tls) a.insert(a.end(), {"--nats-tls-ca", node_keys.tls_ca});
  if (!o.max_delay_us.empty()) a.insert(a.end(), {"--max-delay-us", o.max_delay_us});
  if (!o.publish_hz.empty()) a.insert(a.end(), {"--publish-hz", o.publish_hz});
  if (!o.udp_key.empty()) a.insert(a.end(), {"--udp-key", o.udp_key});
  if (!o.swap_models.empty()) a.insert(a.end(), {"--control", p.control});
  return a;
}

Processes start_processes(const Options& o) {
  Processes p;
  if (o.nats) p.server = start_nats_server(o, p.nats_url);
  p.udp_port = free_port(SOCK_DGRAM);
  p.udp = "127.0.0.1:" + std::to_string(p.udp_port);
  p.pub = "tcp://127.0.0.1:" + std::to_string(free_port(SOCK_STREAM));
  p.control = "tcp://127.0.0.1:" + std::to_string(free_port(SOCK_STREAM));
  p.node = spawn(node_arguments(o, p), "exec kinespec");
  if (o.dashboard) {
    // OSC to a port nobody reads: the datagrams are built and sent all the same
    const std::string osc = "127.0.0.1:" + std::to_string(free_port(SOCK_DGRAM));
    p.dash = spawn({o.kinespec, "dashboard", "--node", p.pub, "--http", "127.0.0.1:0", "--osc", osc},
                   "exec kinespec dashboard");
  }
  // for a soak script that adds senders of its own (scripts/soak.py)
  std::fprintf(stderr, "load_node: node pid %d udp %s pub %s\n", int(p.node), p.udp.c_str(),
               p.pub.c_str());
  return p;
}

void stop(pid_t& pid, int sig) {
  if (pid <= 0) return;
  ::kill(pid, sig);
  int status = 0;
  ::waitpid(pid, &status, 0);
  pid = -1;
}

/// CPU seconds so far of the node, this tool, the server and the dashboard (-1: not running).
struct CpuTimes {
  double node = 0, tool = 0, server = -1, dash = -1;
};

CpuTimes cpu_times(const Processes& p) {
  CpuTimes c;
  c.node = cpu_seconds(p.node);
  c.tool = own_cpu_seconds();
  if (p.server > 0) c.server = cpu_seconds(p.server);
  if (p.dash > 0) c.dash = cpu_seconds(p.dash);
  return c;
}

/// What the subscriber saw: every update's latency, split where it goes, and the node's status.
struct Measurements {
  // Set 2 s into the run: the start (500 windows filling, connections warming up) is not in the
  // percentiles (nor in the node's longest round); its worst latency is reported on its own.
  std::atomic<std::uint64_t> from_ns{~0ull}, until_ns{~0ull};
  std::uint64_t warmup_max_us = 0;
  std::vector<std::uint32_t> lat, lat_in, lat_proc, lat_out;
  std::vector<std::array<std::uint64_t, 4>> slow;  // capture, node receive, publish, subscriber
  std::uint64_t updates = 0, node_in = 0, node_drops = 0, ended = 0;
  std::map<std::string, std::uint64_t> by_model;
  double node_max_round_us = 0;
  int statuses = 0, colocated = 0;

  void status(const wire::NodeStatus& st) {
    node_in = st.frames_in();
    if (st.time_ns() >= from_ns.load()) {
      node_max_round_us = std::max(node_max_round_us, st.max_round_us());
      if (st.time_ns() <= until_ns.load()) {  // (idle after it, it may pin again)
        ++statuses;
        colocated += st.has_colocated_cpu();
      }
    }
    node_drops = 0;
    for (const auto& d : st.drops()) node_drops += d.count();
  }

  /// One of the load's updates, received at `now`; false if it is not counted (an end).
  bool update(const wire::FeatureUpdate& u, std::uint64_t now) {
    if (u.ended()) {  // (the node is stopped after the reader: none is from its shutdown)
      ++ended;
      return false;
    }
    ++by_model[u.model()];
    ++updates;
    const std::uint64_t total_us = (now - u.capture_time_ns()) / 1000;
    if (total_us > 2000 && slow.size() < 100000)
      slow.push_back({u.capture_time_ns(), u.receive_time_ns(), u.publish_time_ns(), now});
    if (u.capture_time_ns() < from_ns.load()) {
      warmup_max_us = std::max(warmup_max_us, total_us);
      return true;
    }
    lat.push_back(std::uint32_t(total_us));
    auto us = [](std::uint64_t a, std::uint64_t b) {
      return std::uint32_t(b > a ? (b - a) / 1000 : 0);
    };
    lat_in.push_back(us(u.capture_time_ns(), u.receive_time_ns()));
    lat_proc.push_back(us(u.receive_time_ns(), u.publish_time_ns()));
    lat_out.push_back(us(u.publish_time_ns(), now));
    return true;
  }
};

/// Reads updates and statuses until `done` and 1.5 s without an update.
void read_updates(ks::UpdateSource& source, Measurements& m, const std::atomic<bool>& done) {
  std::string_view topic, body;
  // the next message of either transport (waiting up to 20 ms for the first of a batch)
  auto next = [&](bool first) {
    return source.next(first, std::chrono::milliseconds(20), topic, body);
  };
  wire::FeatureUpdate u;
  wire::NodeStatus st;
  auto quiet_since = std::chrono::steady_clock::now();
  while (true) {
    bool got = false;  // quiet = no updates (the status keeps coming)
    for (bool first = true; next(first); first = false) {
      const auto now = ks::now_ns();
      if (topic == "status") {
        st.ParseFromArray(body.data(), int(body.size()));
        m.status(st);
        continue;
      }
      u.ParseFromArray(body.data(), int(body.size()));
      // only the load's own performers p0..pN (a soak adds other senders of its own)
      if (u.stream_id().size() < 2 || u.stream_id()[0] != 'p' ||
          !std::isdigit(static_cast<unsigned char>(u.stream_id()[1])))
        continue;
      got |= m.update(u, now);
    }
    if (got) quiet_since = std::chrono::steady_clock::now();
    if (done && std::chrono::steady_clock::now() - quiet_since > std::chrono::milliseconds(1500))
      break;
  }
}

/// The subscriber: the node's PUB, or with --nats its subjects.
std::unique_ptr<ks::UpdateSource> make_source(const Options& o, const Processes& p) {
  ks::UpdateSourceOptions so;
  so.endpoint = p.pub;
  so.rcvhwm = 0;
  so.rcvbuf = 8 << 20;
  if (o.nats) {
    so.nats_url = p.nats_url;
    so.nats_credentials = nats_credentials(o, "reader");
  }
  so.client_name = "load_node";
  return std::make_unique<ks::UpdateSource>(so);
}

/// --swap-models: 10 loads over the run, from 2 s on, each answered before the next.
std::thread start_swaps(const Options& o, zmq::context_t& ctx, const std::string& control,
                        const std::atomic<bool>& done, int& ok, int& failed) {
  return std::thread([&o, &ctx, control, &done, &ok, &failed] {
    zmq::socket_t req(ctx, zmq::socket_type::req);
    req.set(zmq::sockopt::linger, 0);
    req.connect(control);
    const auto t0 = std::chrono::steady_clock::now() + std::chrono::seconds(2);
    const double every_s = std::max(0.1, (o.seconds - 3) / 10);
    for (int i = 0; i < 10 && !done; ++i) {
      std::this_thread::sleep_until(t0 + std::chrono::duration_cast<std::chrono::nanoseconds>(
                                             std::chrono::duration<double>(i * every_s)));
      const std::string& path = o.swap_models[std::size_t(i) % o.swap_models.size()];
      const std::string cmd = "load", body = kl::Model::read_file(path);
      req.send(zmq::buffer(cmd), zmq::send_flags::sndmore);
      req.send(zmq::buffer(path), zmq::send_flags::sndmore);
      req.send(zmq::buffer(body));
      zmq::message_t status, answer;
      (void)req.recv(status);
      (void)req.recv(answer);
      (status.to_string() == "ok" ? ok : failed) += 1;
      if (status.to_string() != "ok")
        std::fprintf(stderr, "load_node: the node refused %s: %s\n", path.c_str(),
                     answer.to_string().c_str());
    }
  });
}

/// The performers: their descriptions and frames over one UDP socket (the node binds a stream to
/// the address and port its description came from), or with --nats each on its subject.
///
/// The load tool must leave the node its share of the 2 cores: frames are encoded by hand from
/// pre-encoded parts (stream id and session per performer; positions and orientation per clip
/// frame) instead of through protobuf, and checked once against protobuf's own encoding; one
/// sendmmsg per group of performers.
class Senders {
 public:
  Senders(const Options& o, const Processes& p, int n, const km::LoadedClip& clip,
          ks::nats::Connection* nats)
      : o_(o), n_(std::size_t(n)), nats_(nats) {
    fd_ = ::socket(AF_INET, SOCK_DGRAM, 0);
    to_.sin_family = AF_INET;
    to_.sin_port = htons(std::uint16_t(p.udp_port));
    to_.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    if (!o.udp_key.empty()) keys_ = ks::DatagramKeys::load(o.udp_key);
    const std::string sender =  // (under the sender's own name, as its permission says)
        o.nats ? ks::nats::sender_name(nats_credentials(o, "sender")) : std::string();
    subjects_.resize(n_);
    for (std::size_t p = 0; p < n_; ++p)
      subjects_[p] = "kinespec.frames." + sender + ".p" + std::to_string(p);
    describe(clip);
    encode_parts(clip);
    bufs_.resize(n_);
    msgs_.resize(n_);
    iov_.resize(n_);
  }
  ~Senders() { close(); }
  Senders(const Senders&) = delete;
  Senders& operator=(const Senders&) = delete;

  void close() {
    if (fd_ >= 0) ::close(fd_);
    fd_ = -1;
  }

  void send_descriptions() {
    for (std::size_t p = 0; p < n_; ++p) send_description(p);
  }

  /// Frame k of every performer. Performers are independent senders: performer p sends frame k
  /// at (k + p / n) / rate after `start` (with --burst, all at k / rate, as if one capture system
  /// sent every performer at once).
  void send_period(std::uint64_t k, std::chrono::steady_clock::time_point start) {
    const int n = int(n_);
    const int groups = o_.burst ? 1 : std::min(n, 50);  // wake-ups per period
    int group_start = 0;
    for (int p = 0; p < n; ++p) {
      if (p * groups % n < groups) {  // first performer of a group: send the previous group, wait
        if (p > group_start) flush(group_start, p);
        group_start = p;
        const auto due = start + std::chrono::nanoseconds(
                                     std::int64_t((double(k) + double(p) / n) * 1e9 / o_.rate));
        std::this_thread::sleep_until(due);
        const double late =
            std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - due)
                .count();
        late_max_us = std::max(late_max_us, late);
        if (late > 1000) ++late_groups;
      }
      const std::size_t f = (k + std::size_t(p) * 7) % tails_.size();
      std::string& buf = bufs_[std::size_t(p)];
      encode_frame(buf, heads_[std::size_t(p)], k, ks::now_ns(), tails_[f]);
      if (!keys_.empty()) keys_.sign(buf);
    }
    flush(group_start, n);
  }

  std::uint64_t sent = 0, refused = 0, late_groups = 0;
  double late_max_us = 0;

 private:
  void send_description(std::size_t p) {
    std::string d = descs_[p];
    if (nats_) {
      (void)nats_->publish(subjects_[p], d);
      return;
    }
    if (!keys_.empty()) keys_.sign(d);
    (void)::sendto(fd_, d.data(), d.size(), 0, reinterpret_cast<const sockaddr*>(&to_),
                   sizeof to_);
  }

  // per performer: its id and description
  void describe(const km::LoadedClip& clip) {
    descs_.resize(n_);
    ids_.resize(n_);
    for (std::size_t p = 0; p < n_; ++p) {
      ids_[p] = std::string(1, 'p').append(std::to_string(p));  // (no + chain: GCC 12 -Wrestrict)
      ks::StreamInfo info = ks::describe_clip(clip, ids_[p], std::uint32_t(p + 1));
      info.rate_hz = o_.rate;
      wire::Envelope e;
      ks::to_wire(info, e.mutable_description());
      e.SerializeToString(&descs_[p]);
    }
  }

  // heads (stream id, session) per performer, tails (positions, orientation) per clip frame
  void encode_parts(const km::LoadedClip& clip) {
    const std::size_t frames = clip.clip.frames;
    std::vector<std::vector<float>> pos(frames);
    std::vector<std::array<float, 4>> quat(frames);
    km::Pose pose;
    for (std::size_t f = 0; f < frames; ++f) km::world_frame(clip, f, pose, pos[f], quat[f]);
    heads_.resize(n_);
    for (std::size_t p = 0; p < n_; ++p) {
      std::string& h = heads_[p];
      h.push_back(char(0x0A));  // field 1, length-delimited: stream_id
      ks::append_varint(h, ids_[p].size());
      h += ids_[p];
      h.push_back(char(0x10));  // field 2, varint: session
      ks::append_varint(h, std::uint64_t(p + 1));
    }
    tails_.resize(frames);
    for (std::size_t f = 0; f < frames; ++f) {
      std::string& t = tails_[f];
      t.push_back(char(0x2A));  // field 5, packed floats: positions
      ks::append_varint(t, 4 * pos[f].size());
      t.append(reinterpret_cast<const char*>(pos[f].data()), 4 * pos[f].size());
      t.push_back(char(0x32));  // field 6, packed floats: root orientation
      ks::append_varint(t, 16);
      t.append(reinterpret_cast<const char*>(quat[f].data()), 16);
    }
    check_encoding(pos[3], quat[3]);
  }

  void check_encoding(const std::vector<float>& pos, const std::array<float, 4>& quat) const {
    std::string mine;
    encode_frame(mine, heads_[0], 12345, 678901234567ull, tails_[3]);
    wire::Envelope env;
    auto* fr = env.mutable_frame();
    fr->set_stream_id(ids_[0]);
    fr->set_session(1);
    fr->set_sequence(12345);
    fr->set_capture_time_ns(678901234567ull);
    fr->mutable_positions()->Add(pos.begin(), pos.end());
    fr->mutable_root_orientation()->Add(quat.begin(), quat.end());
    wire::Envelope back;
    if (!back.ParseFromString(mine) || back.SerializeAsString() != env.SerializeAsString()) {
      std::fprintf(stderr, "load_node: hand-encoded frame differs from protobuf's\n");
      std::exit(1);
    }
  }

  void flush(int from, int to_p) {
    if (nats_) {  // (libnats buffers; its flusher thread writes)
      for (int q = from; q < to_p; ++q) {
        if (nats_->publish(subjects_[std::size_t(q)], bufs_[std::size_t(q)]))
          ++sent;
        else
          ++refused;
      }
      return;
    }
    for (int q = from; q < to_p; ++q) {
      const auto i = std::size_t(q);
      iov_[i] = {bufs_[i].data(), bufs_[i].size()};
      msgs_[i] = {};
      msgs_[i].msg_hdr.msg_name = &to_;
      msgs_[i].msg_hdr.msg_namelen = sizeof to_;
      msgs_[i].msg_hdr.msg_iov = &iov_[i];
      msgs_[i].msg_hdr.msg_iovlen = 1;
    }
    int done_n = 0;
    while (done_n < to_p - from) {
      const int r = ::sendmmsg(fd_, msgs_.data() + from + done_n, unsigned(to_p - from - done_n), 0);
      if (r <= 0) {
        refused += std::uint64_t(to_p - from - done_n);
        break;
      }
      done_n += r;
      sent += std::uint64_t(r);
    }
  }

  const Options& o_;
  std::size_t n_;
  ks::nats::Connection* nats_;
  int fd_ = -1;
  sockaddr_in to_{};
  ks::DatagramKeys keys_;
  std::vector<std::string> subjects_, descs_, ids_, heads_, tails_, bufs_;
  std::vector<mmsghdr> msgs_;
  std::vector<iovec> iov_;
};

/// --slow FILE: every update over 2 ms, for a timeline.
void write_slow(const Options& o, const Measurements& m, std::uint64_t start_ns) {
  if (o.slow_file.empty()) return;
  std::ofstream out(o.slow_file);
  out << "# updates over 2 ms: capture time (ms since the first frame), then us spent "
         "send->node, node->publish, publish->subscriber\n";
  for (const auto& e : m.slow)
    out << double(e[0] - start_ns) / 1e6 << ' ' << (e[1] - e[0]) / 1000 << ' '
        << (e[2] - e[1]) / 1000 << ' ' << (e[3] - e[2]) / 1000 << '\n';
}

void set_latencies(Result& r, Measurements& m) {
  for (auto* v : {&m.lat, &m.lat_in, &m.lat_proc, &m.lat_out}) std::sort(v->begin(), v->end());
  auto pct_of = [](const std::vector<std::uint32_t>& v, double q) {
    return v.empty() ? 0.0 : double(v[std::min(v.size() - 1, std::size_t(q * double(v.size())))]);
  };
  r.in_p50 = pct_of(m.lat_in, 0.5);
  r.in_p99 = pct_of(m.lat_in, 0.99);
  r.proc_p50 = pct_of(m.lat_proc, 0.5);
  r.proc_p99 = pct_of(m.lat_proc, 0.99);
  r.out_p50 = pct_of(m.lat_out, 0.5);
  r.out_p99 = pct_of(m.lat_out, 0.99);
  r.p50 = pct_of(m.lat, 0.5);
  r.p90 = pct_of(m.lat, 0.9);
  r.p99 = pct_of(m.lat, 0.99);
  r.max = m.lat.empty() ? 0 : double(m.lat.back());
  r.warmup_max_us = double(m.warmup_max_us);
}

Result result_of(const Options& o, int n, std::uint64_t total, Measurements& m,
                 const Senders& senders, const CpuTimes& cpu0, const CpuTimes& cpu1, double wall) {
  Result r;
  r.performers = n;
  r.sent = senders.sent;
  r.node_in = m.node_in;
  r.node_drops = m.node_drops;
  r.updates = m.updates;
  // updates start at the 4th frame of each stream (3 speeds) and come every hop frames after
  r.expected = std::uint64_t(n) *
               ((total - 3) / std::uint64_t(o.hop) + ((total - 3) % std::uint64_t(o.hop) ? 1 : 0));
  if (o.hop == 1) r.expected = std::uint64_t(n) * (total - 3);
  // with --publish-hz the node publishes as labels change too: no count to expect, the frames
  // the node took (node in = sent) are what is checked
  if (!o.publish_hz.empty()) r.expected = m.updates;
  set_latencies(r, m);
  r.node_cpu_s = cpu1.node - cpu0.node;
  r.tool_cpu_s = cpu1.tool - cpu0.tool;
  if (cpu0.server >= 0) r.server_cpu_s = cpu1.server - cpu0.server;
  if (cpu0.dash >= 0) r.dashboard_cpu_s = cpu1.dash - cpu0.dash;
  r.wall_s = wall;
  r.sender_late_max_us = senders.late_max_us;
  r.sender_late_groups = senders.late_groups;
  r.node_max_round_us = m.node_max_round_us;
  r.statuses = m.statuses;
  r.colocated = m.colocated;
  r.ended = m.ended;
  r.by_model = m.by_model;
  return r;
}

Result run(const Options& o, int n, const km::LoadedClip& clip) {
  Processes procs = start_processes(o);
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  zmq::context_t ctx(1);                       // (--swap-models' control socket)
  std::unique_ptr<ks::nats::Connection> nats;  // --nats: the senders' connection
  if (o.nats)
    nats = std::make_unique<ks::nats::Connection>(procs.nats_url, "load_node senders",
                                                  nats_credentials(o, "sender"));
  auto source = make_source(o, procs);
  std::this_thread::sleep_for(std::chrono::milliseconds(o.nats ? 1500 : 300));  // (leases)

  std::atomic<bool> done{false};
  Measurements m;
  for (auto* v : {&m.lat, &m.lat_in, &m.lat_proc, &m.lat_out})
    v->reserve(std::size_t(double(n) * o.rate * (o.seconds + 2)));
  std::thread reader([&] { read_updates(*source, m, done); });

  Senders senders(o, procs, n, clip, nats.get());
  senders.send_descriptions();
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  int swaps_ok = 0, swaps_failed = 0;
  std::thread swapper;
  if (!o.swap_models.empty())
    swapper = start_swaps(o, ctx, procs.control, done, swaps_ok, swaps_failed);

  const CpuTimes cpu0 = cpu_times(procs);
  const auto total = static_cast<std::uint64_t>(o.seconds * o.rate);
  const auto start = std::chrono::steady_clock::now();
  const std::uint64_t start_ns = ks::now_ns();
  for (std::uint64_t k = 0; k < total; ++k) {
    if (k == std::uint64_t(2 * o.rate)) m.from_ns = ks::now_ns();
    if (k % std::uint64_t(o.rate) == 0 && k > 0) senders.send_descriptions();
    senders.send_period(k, start);
  }
  m.until_ns = ks::now_ns();
  senders.close();
  if (swapper.joinable()) swapper.join();
  const double wall =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  std::this_thread::sleep_for(std::chrono::milliseconds(1200));  // a status after the last frame
  const CpuTimes cpu1 = cpu_times(procs);
  done = true;
  reader.join();
  stop(procs.node, SIGINT);
  stop(procs.dash, SIGINT);
  source.reset();
  nats.reset();
  stop(procs.server, SIGTERM);

  write_slow(o, m, start_ns);
  Result r = result_of(o, n, total, m, senders, cpu0, cpu1, wall);
  r.swaps_ok = swaps_ok;
  r.swaps_failed = swaps_failed;
  return r;
}

void print(const Result& r, const Options& o) {
  const double frames_per_s = double(r.node_in) / r.wall_s;
  std::printf(
      "performers %5d  rate %.0f Hz  hop %d | frames sent %9llu  node in %9llu  node drops %llu | "
      "updates %9llu/%9llu "
      "(lost %lld) | latency us p50 %6.0f p90 %6.0f p99 %6.0f max %7.0f | node cpu %.2f s = %.1f%% "
      "of a core, %.2f us/frame | %s%s\n",
      r.performers, o.rate, o.hop, (unsigned long long)r.sent, (unsigned long long)r.node_in,
      (unsigned long long)r.node_drops, (unsigned long long)r.updates,
      (unsigned long long)r.expected, (long long)r.expected - (long long)r.updates, r.p50, r.p90,
      r.p99, r.max, r.node_cpu_s, 100 * r.node_cpu_s / r.wall_s,
      1e6 * r.node_cpu_s / std::max(1.0, frames_per_s * r.wall_s), r.ok() ? "HOLDS" : "FAILS",
      o.burst ? " (burst)" : "");
  std::printf(
      "    load tool: cpu %.1f%% of a core, worst sender wake-up %.0f us late, %llu of its send "
      "groups over 1 ms late; node: longest processing round %.0f us, on one CPU with its I/O "
      "thread in %d of %d statuses; first 2 s (not in the percentiles): worst latency %.0f us\n"
      "    latency p50/p99 us: send->node %.0f/%.0f, node receive->publish %.0f/%.0f, "
      "publish->subscriber %.0f/%.0f\n",
      100 * r.tool_cpu_s / r.wall_s, r.sender_late_max_us, (unsigned long long)r.sender_late_groups,
      r.node_max_round_us, r.colocated, r.statuses, r.warmup_max_us, r.in_p50, r.in_p99, r.proc_p50,
      r.proc_p99, r.out_p50, r.out_p99);
  if (!o.swap_models.empty()) {
    std::printf(
        "    model swaps: %d answered ok, %d refused; streams ended during the run: %llu; "
        "updates by model:",
        r.swaps_ok, r.swaps_failed, (unsigned long long)r.ended);
    for (const auto& [id, count] : r.by_model)
      std::printf(" %s %llu", id.c_str(), (unsigned long long)count);
    std::printf("\n");
  }
  if (r.server_cpu_s >= 0)
    std::printf("    nats-server cpu %.2f s = %.1f%% of a core, %.2f us per message in or out\n",
                r.server_cpu_s, 100 * r.server_cpu_s / r.wall_s,
                1e6 * r.server_cpu_s / double(std::max<std::uint64_t>(1, r.sent + r.updates)));
  if (r.dashboard_cpu_s >= 0)
    std::printf("    dashboard (HTTP + OSC at 30 Hz per stream) cpu %.2f s = %.1f%% of a core\n",
                r.dashboard_cpu_s, 100 * r.dashboard_cpu_s / r.wall_s);
  std::fflush(stdout);
}

Options parse_options(int argc, char** argv) {
  Options o;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto next = [&]() -> std::string {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "%s needs a value\n", a.c_str());
        std::exit(2);
      }
      return argv[++i];
    };
    if (a == "--kinespec")
      o.kinespec = next();
    else if (a == "--performers")
      o.performers = std::stoi(next());
    else if (a == "--rate-hz")
      o.rate = std::stod(next());
    else if (a == "--seconds")
      o.seconds = std::stod(next());
    else if (a == "--hop")
      o.hop = std::stoi(next());
    else if (a == "--search")
      o.search = true;
    else if (a == "--burst")
      o.burst = true;
    else if (a == "--coalesce-us")
      o.coalesce_us = next();
    else if (a == "--max-delay-us")
      o.max_delay_us = next();
    else if (a == "--publish-hz")
      o.publish_hz = next();
    else if (a == "--threads")
      o.threads = next();
    else if (a == "--slow")
      o.slow_file = next();
    else if (a == "--udp-key")
      o.udp_key = next();
    else if (a == "--swap-models") {
      std::stringstream list(next());
      for (std::string f; std::getline(list, f, ',');) o.swap_models.push_back(f);
    } else if (a == "--nats")
      o.nats = true;
    else if (a == "--nats-tls")
      o.nats = o.nats_tls = true;
    else if (a == "--dashboard")
      o.dashboard = true;
    else {
      std::fprintf(stderr,
                   "usage: load_node --kinespec PATH [--dashboard] [--performers N] [--rate-hz R] "
                   "[--seconds S] [--hop H] [--coalesce-us U] [--max-delay-us U] [--publish-hz R] "
                   "[--burst] [--search] [--threads N] [--slow FILE] [--udp-key FILE] "
                   "[--swap-models A.json,B.json] [--nats [--nats-tls]]\n");
      std::exit(2);
    }
  }
  return o;
}

/// --search: doubles, then bisects N to the largest N with zero loss and p99 < 2 ms.
void search(const Options& o, const km::LoadedClip& clip) {
  int lo = 0, hi = o.performers;
  while (true) {  // grow until it fails
    const Result r = run(o, hi, clip);
    print(r, o);
    if (!r.ok()) break;
    lo = hi;
    hi *= 2;
  }
  while (hi - lo > std::max(10, lo / 20)) {
    const int mid = (lo + hi) / 2;
    const Result r = run(o, mid, clip);
    print(r, o);
    (r.ok() ? lo : hi) = mid;
  }
  std::printf("largest N that holds (zero loss, p99 < 2 ms): %d performers at %.0f Hz, hop %d\n",
              lo, o.rate, o.hop);
}

}  // namespace

int main(int argc, char** argv) {
  Options o = parse_options(argc, argv);
  for (const auto& path : o.swap_models) {  // (read by the swapping thread: a bad one said here)
    try {
      (void)kl::Model::read_file(path);
    } catch (const std::exception& e) {
      std::fprintf(stderr, "load_node: --swap-models: %s\n", e.what());
      return 2;
    }
  }
  if (o.nats) prepare_nats(o);
  const char* env = std::getenv("KINESPEC_CMU_DIR");
  const auto clip =
      km::load_clip(std::string(env ? env : KINESPEC_DEFAULT_CMU_DIR) + "/modern/05_04.bvh");
  if (o.search)
    search(o, clip);
  else
    print(run(o, o.performers, clip), o);
  return 0;
}
