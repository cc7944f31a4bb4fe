#include "dashboard.hpp"

#include <boost/asio.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>
#include <chrono>
#include <cmath>
#include <deque>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <set>
#include <sstream>
#include <utility>  // before Asio: boost 1.74 uses std::exchange without it
#include <zmq.hpp>

#include "kinespec.pb.h"
#include "osc.hpp"
#include "stream/control_client.hpp"
#include "stream/log.hpp"
#include "stream/model.hpp"
#include "stream/transport.hpp"

namespace kinespec::room {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
using tcp = asio::ip::tcp;
using nlohmann::json;
using clock = std::chrono::steady_clock;

namespace {

json num(double x) { return std::isfinite(x) ? json(x) : json(nullptr); }

struct Sample {
  double t, q1, qc;
};

/// A stretch of time one label held (the page's label timeline).
struct Band {
  double t0, t1;
  std::string label;
};
constexpr double kTimelineS = 300;  // what a page that opens sees of the labels

struct Performer {
  wire::FeatureUpdate last;
  std::deque<Band> bands;  // the last kTimelineS
  bool ended = false;
  double last_t = 0, ended_t = 0;
  std::uint64_t updates = 0;
  std::deque<Sample> samples;  // <= 10 a second over history_s
  std::vector<Sample> fresh;   // since the last tick
};

class WsSession;

/// What the sessions share: the state, the file table, the set of browsers. One thread.
struct Hub {
  std::map<std::string, std::pair<std::string, std::string>> files;  // path -> (body, mime)
  std::set<std::shared_ptr<WsSession>> sessions;
  std::function<std::string()> hello;
  std::function<void(std::string_view)> from_page;  // a page's message (teaching commands)
  DashboardCounters* counters = nullptr;
  std::set<std::string> origins;  // allowed Origin values; their host[:port] are allowed Hosts
  std::set<std::string> hosts;
  std::size_t max_clients = 64;
  /// Why an upgrade request is refused ("" when it is not): a page of another origin must not
  /// read the performers (cross-site WebSocket hijacking), nor a rebound DNS name reach it.
  [[nodiscard]] std::string refusal(const http::request<http::string_body>& req) const {
    const auto host = req[http::field::host];
    if (!hosts.count(std::string(host)))
      return "Host '" + std::string(host) + "' is not this dashboard's";
    const auto origin = req[http::field::origin];
    if (!origin.empty() && !origins.count(std::string(origin)))
      return "Origin '" + std::string(origin) + "' is not allowed (--allow-origin)";
    return "";
  }
  void join(const std::shared_ptr<WsSession>& s);
  void leave(const std::shared_ptr<WsSession>& s) {
    sessions.erase(s);
    counters->clients = sessions.size();
  }
  void broadcast(const std::string& text);
};

class WsSession : public std::enable_shared_from_this<WsSession> {
 public:
  WsSession(tcp::socket&& s, Hub& hub) : ws_(std::move(s)), hub_(hub) {}
  void start(http::request<http::string_body> req) {
    ws_.set_option(websocket::stream_base::timeout::suggested(beast::role_type::server));
    ws_.read_message_max(4096);  // the page sends short commands: no buffer grows for more
    ws_.async_accept(req, [self = shared_from_this()](beast::error_code ec) {
      if (ec) return;
      self->hub_.join(self);
      self->read();
    });
  }
  void send(std::shared_ptr<const std::string> m) {
    // A browser that cannot keep up loses its older queued snapshots, never the newest (the
    // one being written stays).
    while (queue_.size() >= 4) queue_.erase(queue_.begin() + 1);
    queue_.push_back(std::move(m));
    if (!writing_) write();
  }

 private:
  void read() {
    ws_.async_read(buf_, [self = shared_from_this()](beast::error_code ec, std::size_t n) {
      if (ec) {
        self->hub_.leave(self);
        return;
      }
      if (self->ws_.got_text())
        self->hub_.from_page(
            std::string_view(static_cast<const char*>(self->buf_.data().data()), n));
      self->buf_.consume(n);
      self->read();
    });
  }
  void write() {
    writing_ = true;
    ws_.text(true);
    ws_.async_write(asio::buffer(*queue_.front()),
                    [self = shared_from_this()](beast::error_code ec, std::size_t) {
                      self->queue_.pop_front();
                      if (ec) {
                        self->hub_.leave(self);
                        return;
                      }
                      if (!self->queue_.empty())
                        self->write();
                      else
                        self->writing_ = false;
                    });
  }
  websocket::stream<beast::tcp_stream> ws_;
  beast::flat_buffer buf_;
  std::deque<std::shared_ptr<const std::string>> queue_;
  bool writing_ = false;
  Hub& hub_;
};

void Hub::join(const std::shared_ptr<WsSession>& s) {
  sessions.insert(s);
  counters->clients = sessions.size();
  s->send(std::make_shared<const std::string>(hello()));
}

void Hub::broadcast(const std::string& text) {
  auto m = std::make_shared<const std::string>(text);
  for (const auto& s : std::vector<std::shared_ptr<WsSession>>(sessions.begin(), sessions.end()))
    s->send(m);
}

class HttpSession : public std::enable_shared_from_this<HttpSession> {
 public:
  HttpSession(tcp::socket&& s, Hub& hub) : stream_(std::move(s)), hub_(hub) {}
  void read() {
    parser_.emplace();
    parser_->header_limit(8192);
    parser_->body_limit(4096);
    stream_.expires_after(std::chrono::seconds(60));
    http::async_read(stream_, buf_, *parser_,
                     [self = shared_from_this()](beast::error_code ec, std::size_t) {
                       if (ec == http::error::header_limit) {
                         self->req_ = {};
                         return self->refuse(http::status::request_header_fields_too_large,
                                             "request headers over 8 KiB");
                       }
                       if (ec) return;
                       self->req_ = self->parser_->release();
                       self->on_request();
                     });
  }

 private:
  void on_request() {
    auto res = std::make_shared<http::response<http::string_body>>();
    if (websocket::is_upgrade(req_)) {
      if (const auto why = hub_.refusal(req_); !why.empty()) {
        ++hub_.counters->refused_origin;
        return refuse(http::status::forbidden, why);
      }
      if (hub_.sessions.size() >= hub_.max_clients) {
        ++hub_.counters->refused_full;
        return refuse(http::status::service_unavailable,
                      std::to_string(hub_.max_clients) + " clients already");
      }
      stream_.expires_never();
      std::make_shared<WsSession>(stream_.release_socket(), hub_)->start(std::move(req_));
      return;
    }
    res->version(req_.version());
    res->keep_alive(req_.keep_alive());
    res->set(http::field::server, "kinespec dashboard");
    std::string path(req_.target());
    if (const auto q = path.find('?'); q != std::string::npos) path.resize(q);
    if (path == "/") path = "/index.html";
    const auto it = hub_.files.find(path);
    if (req_.method() != http::verb::get && req_.method() != http::verb::head) {
      res->result(http::status::method_not_allowed);
      res->body() = "GET only\n";
    } else if (it == hub_.files.end()) {
      res->result(http::status::not_found);
      res->set(http::field::content_type, "text/plain");
      res->body() = "not found: " + path + "\n";
    } else {
      res->result(http::status::ok);
      res->set(http::field::content_type, it->second.second);
      res->set(http::field::cache_control, "no-cache");
      if (req_.method() == http::verb::get) res->body() = it->second.first;
    }
    res->prepare_payload();
    if (req_.method() == http::verb::head && it != hub_.files.end())
      res->content_length(it->second.first.size());  // what GET would send
    write(res);
  }

  /// An answer and the end of the connection.
  void refuse(http::status status, const std::string& why) {
    auto res = std::make_shared<http::response<http::string_body>>(status, req_.version());
    res->set(http::field::server, "kinespec dashboard");
    res->set(http::field::content_type, "text/plain");
    res->body() = why + "\n";
    res->keep_alive(false);
    res->prepare_payload();
    write(res);
  }

  void write(const std::shared_ptr<http::response<http::string_body>>& res) {
    http::async_write(stream_, *res,
                      [self = shared_from_this(), res](beast::error_code ec, std::size_t) {
                        if (ec || !res->keep_alive()) {
                          beast::error_code ignore;
                          self->stream_.socket().shutdown(tcp::socket::shutdown_send, ignore);
                          return;
                        }
                        self->read();
                      });
  }
  beast::tcp_stream stream_;
  beast::flat_buffer buf_;
  std::optional<http::request_parser<http::string_body>> parser_;
  http::request<http::string_body> req_;
  Hub& hub_;
};

std::string mime_of(const std::filesystem::path& p) {
  const auto e = p.extension().string();
  if (e == ".html") return "text/html; charset=utf-8";
  if (e == ".js") return "text/javascript; charset=utf-8";
  if (e == ".css") return "text/css; charset=utf-8";
  if (e == ".png") return "image/png";
  if (e == ".svg") return "image/svg+xml";
  return "text/plain; charset=utf-8";
}

}  // namespace

struct Dashboard::Impl {
  DashboardConfig cfg;
  asio::io_context io{1};
  std::unique_ptr<tcp::acceptor> acceptor;
  asio::steady_timer accept_timer{io};  // between accept attempts that fail
  zmq::context_t zctx{1};
  zmq::socket_t sub{zctx, zmq::socket_type::sub};
  std::vector<OscOut> osc;
  Hub hub;
  DashboardCounters counters;
  std::vector<std::pair<std::string, std::array<double, 2>>> categories;
  std::map<std::string, Performer> performers;
  wire::FeatureUpdate u;
  wire::NodeStatus status;
  /// --control: the node's control socket, the page's commands waiting for it (command name,
  /// request), the node's last teaching state (JSON) and the model whose centroids are shown.
  std::optional<stream::ControlClient> control;
  std::deque<std::pair<std::string, std::vector<std::string>>> commands;
  json teaching = nullptr;
  std::string model_id;
  bool fresh_status = false;
  std::uint64_t last_frames_in = 0;
  double last_status_t = -1, frames_per_s = 0, last_heard_t = 0;
  clock::time_point start = clock::now();

  double now_s() const { return std::chrono::duration<double>(clock::now() - start).count(); }

  void load_assets() {
    namespace fs = std::filesystem;
    if (!fs::is_regular_file(fs::path(cfg.assets) / "index.html"))
      throw std::runtime_error("dashboard assets: " + cfg.assets +
                               "/index.html not found (--assets DIR)");
    for (const auto& e : fs::recursive_directory_iterator(cfg.assets)) {
      if (!e.is_regular_file()) continue;
      std::ifstream in(e.path(), std::ios::binary);
      std::ostringstream ss;
      ss << in.rdbuf();
      const std::string rel = "/" + fs::relative(e.path(), cfg.assets).generic_string();
      hub.files[rel] = {ss.str(), mime_of(e.path())};
    }
  }

  void drain() {
    zmq::message_t topic, body;
    const auto now = clock::now();
    const double t = now_s();
    for (int n = 0; n < 100000 && sub.recv(topic, zmq::recv_flags::dontwait); ++n) {
      if (!topic.more() || !sub.recv(body, zmq::recv_flags::none)) continue;
      last_heard_t = t;
      const std::string_view tp(static_cast<const char*>(topic.data()), topic.size());
      if (tp == "status") {
        if (status.ParseFromArray(body.data(), int(body.size()))) {
          if (last_status_t >= 0 && t > last_status_t)
            frames_per_s = double(status.frames_in() - last_frames_in) / (t - last_status_t);
          last_frames_in = status.frames_in();
          last_status_t = t;
          fresh_status = true;
          if (control && status.model() != model_id) {  // show its movements in the plane
            model_id = status.model();
            command("show", {"show"});
          }
        }
        continue;
      }
      if (!u.ParseFromArray(body.data(), int(body.size()))) continue;
      ++counters.updates;
      for (auto& o : osc) {
        o.send(u, now);
        counters.osc_sent = o.sent();
        counters.osc_errors = o.errors();
      }
      Performer& p = performers[u.stream_id()];
      if (u.ended()) {
        p.ended = true;
        p.ended_t = t;
        p.last.set_end_reason(u.end_reason());
        continue;
      }
      if (p.ended) {  // a new session of the same stream
        p = Performer{};
      }
      p.last.Swap(&u);
      p.last_t = t;
      ++p.updates;
      if (const std::string& l = p.last.label(); !l.empty()) {
        if (!p.bands.empty() && p.bands.back().label == l && t - p.bands.back().t1 < 1)
          p.bands.back().t1 = t;
        else
          p.bands.push_back({t, t, l});
        while (p.bands.front().t1 < t - kTimelineS) p.bands.pop_front();
      }
      if (p.samples.empty() || t - p.samples.back().t >= 0.1) {
        const Sample s{t, p.last.q1(), p.last.qc()};
        p.samples.push_back(s);
        p.fresh.push_back(s);
        while (!p.samples.empty() && t - p.samples.front().t > cfg.history_s) p.samples.pop_front();
      }
    }
  }

  /// Queues a request for the node's control socket (at most 32 wait; the page is told).
  void command(const std::string& name, std::vector<std::string> request) {
    if (commands.size() >= 32) {
      hub.broadcast(json{{"type", "teach"},
                         {"command", name},
                         {"ok", false},
                         {"message", "32 commands wait for the node already"}}
                        .dump());
      return;
    }
    commands.emplace_back(name, std::move(request));
  }

  /// A page's message: {"type":"teach","command":C,"stream":S,"label":L} with C one of
  /// example (S, L), stop (S), undo, examples, train, rollback.
  void from_page(std::string_view text) {
    const json m = json::parse(text, nullptr, false);
    if (!m.is_object() || m.value("type", "") != "teach") return;
    const std::string c = m.value("command", "");
    const auto str = [&](const char* k) {
      const auto it = m.find(k);
      return it != m.end() && it->is_string() ? it->get<std::string>() : std::string();
    };
    const auto refuse = [&](const std::string& why) {
      hub.broadcast(
          json{{"type", "teach"}, {"command", c}, {"ok", false}, {"message", why}}.dump());
    };
    if (!control) return refuse("this dashboard was started without --control: it cannot teach");
    if (c == "example")
      command(c, {c, str("stream"), str("label")});
    else if (c == "stop")
      command(c, {c, str("stream")});
    else if (c == "undo" || c == "examples" || c == "train" || c == "rollback")
      command(c, {c});
    else
      refuse("'" + c + "' is no teaching command");
  }

  /// Sends the next waiting command once the last is answered, and tells every page the answer.
  void serve_commands() {
    if (!control) return;
    if (auto r = control->poll()) {
      const std::string name = commands.front().first;
      commands.pop_front();
      json out{{"type", "teach"}, {"command", name}, {"ok", r->ok}, {"message", r->text}};
      if (r->ok && name == "show") {
        const json j = json::parse(r->text, nullptr, false);
        if (j.is_object() && j.contains("model")) {
          categories.clear();
          for (const auto& c : j["model"].value("centroids", json::array()))
            categories.push_back({c.value("name", ""), {c.value("q1", 0.0), c.value("qc", 0.0)}});
          hub.broadcast(json{{"type", "categories"},
                             {"model", j["model"].value("id", "")},
                             {"categories", categories_json()}}
                            .dump());
        }
        return;
      }
      if (r->ok && name != "rollback") {  // the teaching commands answer with their state
        json j = json::parse(r->text, nullptr, false);
        if (j.is_object()) {
          out["message"] = j.value("message", "");
          teaching = j.value("teaching", json(nullptr));
          out["teaching"] = teaching;
          if (j.contains("model")) out["model"] = j["model"];
        }
      } else if (r->ok) {
        out["message"] = "labelling with " + r->text;
      }
      hub.broadcast(out.dump());
    }
    if (!control->busy() && !commands.empty())
      (void)control->send(commands.front().second,
                          std::chrono::seconds(commands.front().first == "train" ? 60 : 5));
  }

  json categories_json() const {
    json cats = json::array();
    for (const auto& [n, c] : categories) cats.push_back({{"name", n}, {"q1", c[0]}, {"qc", c[1]}});
    return cats;
  }

  static json sample_list(const auto& samples) {
    json a = json::array();
    for (const auto& s : samples)
      a.push_back({std::round(s.t * 1000) / 1000, num(s.q1), num(s.qc)});
    return a;
  }

  std::string hello() const {
    json ps = json::array();
    for (const auto& [id, p] : performers) {
      json bands = json::array();
      for (const auto& b : p.bands) bands.push_back({b.t0, b.t1, b.label});
      ps.push_back({{"id", id}, {"samples", sample_list(p.samples)}, {"bands", bands}});
    }
    return json{{"type", "hello"},
                {"version", KINESPEC_VERSION},
                {"node", cfg.node},
                {"history_s", cfg.history_s},
                {"categories", categories_json()},
                {"performers", ps},
                {"teach", control.has_value()},
                {"teaching", teaching}}
        .dump();
  }

  void tick() {
    const double t = now_s();
    // ended streams stay (greyed) for the history, then go
    for (auto it = performers.begin(); it != performers.end();)
      if (it->second.ended && t - it->second.ended_t > cfg.history_s)
        it = performers.erase(it);
      else
        ++it;
    if (hub.sessions.empty()) {
      for (auto& [id, p] : performers) p.fresh.clear();
      fresh_status = false;
      return;
    }
    json ps = json::array(), samples = json::object();
    for (auto& [id, p] : performers) {
      const auto& l = p.last;
      ps.push_back({{"id", id},
                    {"label", l.label()},
                    {"confidence", l.confidence()},
                    {"runner_up", l.runner_up()},
                    {"raw_label", l.raw_label()},
                    {"fill", l.window_fill()},
                    {"q1", num(l.q1())},
                    {"qc", num(l.qc())},
                    {"ended", p.ended},
                    {"end_reason", l.end_reason()},
                    {"updates", p.updates},
                    {"age_s", t - p.last_t}});
      if (!p.fresh.empty()) samples[id] = sample_list(p.fresh);
      p.fresh.clear();
    }
    json st = nullptr;
    if (fresh_status) {
      json drops = json::object();
      for (const auto& d : status.drops()) drops[d.reason()] = d.count();
      st = {{"active_streams", status.active_streams()},
            {"frames_in", status.frames_in()},
            {"updates_out", status.updates_out()},
            {"frames_per_s", frames_per_s},
            {"latency_p50_us", status.latency_p50_us()},
            {"latency_p90_us", status.latency_p90_us()},
            {"latency_p99_us", status.latency_p99_us()},
            {"latency_max_us", status.latency_max_us()},
            {"streams_refused", status.streams_refused()},
            {"streams_closed", status.streams_closed()},
            {"drops", drops},
            {"model", status.model()},
            {"previous_model", status.previous_model()}};
      if (status.has_recording()) {
        const auto& r = status.recording();
        st["recording"] = {{"path", r.path()},
                           {"failing", r.failing()},
                           {"error", r.error()},
                           {"records", r.records()},
                           {"bytes", r.bytes()},
                           {"lost_records", r.lost_records()},
                           {"lost_bytes", r.lost_bytes()}};
      }
      fresh_status = false;
    }
    ++counters.ticks;
    hub.broadcast(json{
        {"type", "tick"},
        {"t", t},
        {"node_silent_s", t - last_heard_t},
        {"performers", ps},
        {"samples", samples},
        {"status",
         st}}.dump());
  }

  void accept() {
    acceptor->async_accept([this](beast::error_code ec, tcp::socket s) {
      if (!ec) {
        std::make_shared<HttpSession>(std::move(s), hub)->read();
        return accept();
      }
      // out of descriptors (EMFILE) or the like: the next accept fails alike at once, so wait
      // a little instead of spinning
      if (!accept_warned_)
        stream::log(stream::LogLevel::warn, "dashboard: cannot accept a connection (" +
                                                ec.message() + "); trying again every 100 ms");
      accept_warned_ = true;
      accept_timer.expires_after(std::chrono::milliseconds(100));
      accept_timer.async_wait([this](beast::error_code) { accept(); });
    });
  }
  bool accept_warned_ = false;
};

Dashboard::Dashboard(DashboardConfig cfg) : impl_(std::make_unique<Impl>()) {
  Impl& m = *impl_;
  m.cfg = std::move(cfg);
  m.hub.counters = &m.counters;
  m.hub.hello = [&m] { return m.hello(); };
  m.hub.from_page = [&m](std::string_view text) { m.from_page(text); };
  if (!m.cfg.control.empty()) {
    m.control.emplace(m.zctx, m.cfg.control, m.cfg.curve);
    m.command("examples", {"examples"});  // what the session holds already
  }
  if (!m.cfg.model.empty()) {
    const auto model = stream::Model::load(m.cfg.model);
    for (std::size_t i = 0; i < model.categories(); ++i)
      if (i < model.feature_centroids.size())
        m.categories.push_back({model.classifier.names[i], model.feature_centroids[i]});
  }
  for (const auto& o : m.cfg.osc) m.osc.emplace_back(o, m.cfg.osc_hz);
  m.sub.set(zmq::sockopt::subscribe, "f/");
  m.sub.set(zmq::sockopt::subscribe, "status");
  m.sub.set(zmq::sockopt::rcvhwm, 200000);
  m.sub.set(zmq::sockopt::linger, 0);
  stream::make_curve_client(m.sub, m.cfg.curve);
  stream::connect_socket(m.sub, m.cfg.node);
  if (!m.cfg.http.empty()) {
    m.load_assets();
    const auto ep = stream::parse_udp_endpoint(m.cfg.http);  // HOST:PORT, resolved
    m.acceptor = std::make_unique<tcp::acceptor>(m.io);
    const tcp::endpoint tep(ep.address(), ep.port());
    m.acceptor->open(tep.protocol());
    m.acceptor->set_option(asio::socket_base::reuse_address(true));  // TCP TIME_WAIT only
    beast::error_code ec;
    m.acceptor->bind(tep, ec);
    if (ec)
      throw std::runtime_error("--http " + m.cfg.http + ": cannot bind: " + ec.message() +
                               (ec == beast::errc::address_in_use ? " (choose another port)" : ""));
    m.acceptor->listen();
    const auto bound = m.acceptor->local_endpoint();
    const std::string port = std::to_string(bound.port());
    const std::string addr = bound.address().is_v6() ? "[" + bound.address().to_string() + "]"
                                                     : bound.address().to_string();
    std::vector<std::string> own = {addr + ":" + port};
    if (bound.address().is_loopback())
      own.insert(own.end(), {"localhost:" + port, "127.0.0.1:" + port, "[::1]:" + port});
    for (const auto& h : own) {
      m.hub.hosts.insert(h);
      m.hub.origins.insert("http://" + h);
    }
    for (const auto& o : m.cfg.allow_origins) {
      m.hub.origins.insert(o);
      if (const auto at = o.find("://"); at != std::string::npos)
        m.hub.hosts.insert(o.substr(at + 3));
    }
    m.hub.max_clients = m.cfg.max_clients;
    if (!bound.address().is_loopback())
      stream::log(stream::LogLevel::warn,
                  "dashboard: --http " + m.cfg.http +
                      " serves every performer's labels beyond "
                      "this machine, unencrypted; pages of other origins are refused, but anyone "
                      "who can reach the port can read them");
  }
}

Dashboard::~Dashboard() = default;

std::string Dashboard::http_endpoint() const {
  if (!impl_->acceptor) return "";
  const auto ep = impl_->acceptor->local_endpoint();
  return ep.address().to_string() + ":" + std::to_string(ep.port());
}

const DashboardCounters& Dashboard::counters() const noexcept { return impl_->counters; }

void Dashboard::run(const std::atomic<bool>& stop) {
  Impl& m = *impl_;
  if (m.acceptor) m.accept();
  asio::steady_timer drain_timer(m.io), tick_timer(m.io);
  std::function<void()> drain = [&] {
    m.drain();
    m.serve_commands();
    if (stop.load()) {
      m.io.stop();
      return;
    }
    drain_timer.expires_after(std::chrono::milliseconds(20));
    drain_timer.async_wait([&](beast::error_code ec) {
      if (!ec) drain();
    });
  };
  std::function<void()> tick = [&] {
    m.tick();
    tick_timer.expires_after(std::chrono::milliseconds(100));
    tick_timer.async_wait([&](beast::error_code ec) {
      if (!ec) tick();
    });
  };
  drain();
  tick();
  m.io.run();
}

}  // namespace kinespec::room
