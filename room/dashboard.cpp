// The dashboard: the rooms of room/ put together on one io_context (listener, http_session,
// websocket_session, shared_state, as Beast's chat-multi example), with the node's PUB read on
// a thread of its own (node_reader: OSC out at the node's timing).
#include "dashboard.hpp"

#include <boost/asio/io_context.hpp>
#include <boost/asio/steady_timer.hpp>
#include <chrono>
#include <functional>
#include <optional>
#include <utility>  // before Asio: boost 1.74 uses std::exchange without it

#include "listener.hpp"
#include "node_reader.hpp"
#include "room_state.hpp"
#include "shared_state.hpp"
#include "stream/log.hpp"
#include "learn/model.hpp"
#include "teach_relay.hpp"

namespace kinespec::room {

using clock = std::chrono::steady_clock;

struct Dashboard::Impl {
  explicit Impl(DashboardConfig c)
      : cfg(std::move(c)),
        room(cfg.node, cfg.history_s),
        relay(cfg.control, cfg.curve, room, pages),
        reader(cfg, counters) {}
  DashboardConfig cfg;
  boost::asio::io_context io{1};
  DashboardCounters counters;
  SharedState pages;
  RoomState room;
  TeachRelay relay;
  NodeReader reader;
  std::optional<Listener> listener;
  NodeReader::Batch batch;
  clock::time_point start = clock::now();

  double now_s() const { return std::chrono::duration<double>(clock::now() - start).count(); }

  void drain() {
    reader.take(batch);
    const double t = now_s();
    for (std::size_t i = 0; i < batch.n_updates; ++i) room.add(batch.updates[i], t);
    for (std::size_t i = 0; i < batch.n_statuses; ++i) room.add(batch.statuses[i], t);
    relay.poll();
  }

  void tick() {
    const double t = now_s();
    if (!pages.anyone()) return room.skip_tick(t);
    ++counters.ticks;
    pages.broadcast(room.tick(t));
  }
};

Dashboard::Dashboard(DashboardConfig cfg) : impl_(std::make_unique<Impl>(std::move(cfg))) {
  Impl& m = *impl_;
  m.pages.counters = &m.counters;
  m.pages.hello = [&m](bool may_teach) { return m.room.hello(may_teach && m.relay.enabled()); };
  m.pages.teacher_says = [&m](std::string_view text) { m.relay.from_page(text); };
  if (!m.cfg.control.empty())
    m.pages.gate = TeachGate(m.cfg.teach_token.empty() ? TeachGate::make_token() : m.cfg.teach_token,
                             m.cfg.remote_teach);
  else if (!m.cfg.teach_token.empty() || m.cfg.remote_teach)
    throw std::invalid_argument("a teaching token and --remote-teach are for --control");
  if (!m.cfg.model.empty()) {
    const auto model = learn::Model::load(m.cfg.model);
    for (std::size_t i = 0; i < model.categories() && i < model.feature_centroids.size(); ++i)
      m.room.categories.push_back({model.classifier.names[i], model.feature_centroids[i]});
  }
  if (m.cfg.http.empty()) return;
  m.pages.load_assets(m.cfg.assets);
  m.listener.emplace(m.io, m.cfg.http, m.pages);
  std::set<std::string> hosts, origins;
  for (const auto& h : m.listener->own_hosts()) {
    hosts.insert(h);
    origins.insert("http://" + h);
  }
  for (const auto& o : m.cfg.allow_origins) {
    origins.insert(o);
    if (const auto at = o.find("://"); at != std::string::npos) hosts.insert(o.substr(at + 3));
  }
  m.pages.allow(std::move(hosts), std::move(origins), m.cfg.max_clients);
  if (!m.listener->endpoint().address().is_loopback())
    stream::log(stream::LogLevel::warn,
                "dashboard: --http " + m.cfg.http +
                    " serves every performer's labels beyond this machine, unencrypted; pages "
                    "of other origins are refused, but anyone who can reach the port can read "
                    "them" +
                    (!m.pages.gate.enabled() ? std::string()
                     : m.cfg.remote_teach
                         ? "; with --remote-teach, anyone who holds the teaching token and "
                           "reaches the port can change the room's model"
                         : "; teaching only from pages on this machine (--remote-teach for others)"));
}

Dashboard::~Dashboard() = default;

std::string Dashboard::http_endpoint() const {
  if (!impl_->listener) return "";
  const auto ep = impl_->listener->endpoint();
  return ep.address().to_string() + ":" + std::to_string(ep.port());
}

const std::string& Dashboard::following() const noexcept { return impl_->reader.where(); }

std::string Dashboard::teach_url() const {
  if (!impl_->pages.gate.enabled() || !impl_->listener) return "";
  const auto ep = impl_->listener->endpoint();
  // (bound to every address: this machine's own page is the one that may teach by default)
  const auto a = ep.address();
  const std::string host = a.is_unspecified() ? (a.is_v6() ? "[::1]" : "127.0.0.1")
                           : a.is_v6()        ? "[" + a.to_string() + "]"
                                              : a.to_string();
  return "http://" + host + ":" + std::to_string(ep.port()) + "/#teach=" +
         impl_->pages.gate.token();
}

const DashboardCounters& Dashboard::counters() const noexcept { return impl_->counters; }

void Dashboard::run(const std::atomic<bool>& stop) {
  Impl& m = *impl_;
  m.reader.start();
  if (m.listener) m.listener->accept();
  boost::asio::steady_timer drain_timer(m.io), tick_timer(m.io);
  std::function<void()> drain = [&] {
    m.drain();
    if (stop.load()) {
      m.io.stop();
      return;
    }
    drain_timer.expires_after(std::chrono::milliseconds(20));
    drain_timer.async_wait([&](boost::system::error_code ec) {
      if (!ec) drain();
    });
  };
  std::function<void()> tick = [&] {
    m.tick();
    tick_timer.expires_after(std::chrono::milliseconds(100));
    tick_timer.async_wait([&](boost::system::error_code ec) {
      if (!ec) tick();
    });
  };
  drain();
  tick();
  m.io.run();
}

}  // namespace kinespec::room
