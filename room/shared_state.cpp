#include "shared_state.hpp"

#include <filesystem>
#include <fstream>
#include <sstream>
#include <vector>

#include "stream/json_text.hpp"

namespace kinespec::room {

namespace {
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

void SharedState::load_assets(const std::string& assets) {
  namespace fs = std::filesystem;
  if (!fs::is_regular_file(fs::path(assets) / "index.html"))
    throw std::runtime_error("dashboard assets: " + assets +
                             "/index.html not found (--assets DIR)");
  for (const auto& e : fs::recursive_directory_iterator(assets)) {
    if (!e.is_regular_file()) continue;
    std::ifstream in(e.path(), std::ios::binary);
    std::ostringstream ss;
    ss << in.rdbuf();
    std::string url(1, '/');  // (not "/" + ...: GCC 12 warns of a -Wrestrict it imagines)
    url += fs::relative(e.path(), assets).generic_string();
    files_[url] = {ss.str(), mime_of(e.path())};
  }
}

const std::pair<std::string, std::string>* SharedState::file(const std::string& path) const {
  const auto it = files_.find(path);
  return it == files_.end() ? nullptr : &it->second;
}

void SharedState::allow(std::set<std::string> hosts, std::set<std::string> origins,
                        std::size_t max_clients) {
  hosts_ = std::move(hosts);
  origins_ = std::move(origins);
  max_clients_ = max_clients;
}

std::string SharedState::refusal(
    const boost::beast::http::request<boost::beast::http::string_body>& req) const {
  namespace http = boost::beast::http;
  const auto host = req[http::field::host];
  if (!hosts_.count(std::string(host)))
    return "Host '" + std::string(host) + "' is not this dashboard's";
  const auto origin = req[http::field::origin];
  if (!origin.empty() && !origins_.count(std::string(origin)))
    return "Origin '" + std::string(origin) + "' is not allowed (--allow-origin)";
  return "";
}

void SharedState::join(const std::shared_ptr<Page>& s) {
  sessions_.insert(s);
  counters->clients = sessions_.size();
  s->send(std::make_shared<const std::string>(hello(s->may_teach())));
}

void SharedState::from_page(Page& s, std::string_view text) {
  if (s.may_teach()) {
    if (teacher_says) teacher_says(text);
    return;
  }
  const auto m = nlohmann::json::parse(text, nullptr, false);
  if (!m.is_object() || m.value("type", "") != "teach") return;  // (nothing else is read)
  ++counters->refused_teach;
  s.send(std::make_shared<const std::string>(stream::json_text(
      nlohmann::json{{"type", "teach"},
                     {"command", m.value("command", "")},
                     {"ok", false},
                     {"message", gate.enabled()
                                     ? "this page may only watch: teaching needs the address "
                                       "the dashboard printed (with #teach=...)"
                                     : "this dashboard was started without --control: it "
                                       "cannot teach"}})));
}

void SharedState::leave(const std::shared_ptr<Page>& s) {
  sessions_.erase(s);
  counters->clients = sessions_.size();
}

void SharedState::broadcast(const std::string& text) {
  auto m = std::make_shared<const std::string>(text);
  // (a copy: a failing send may leave() while this iterates)
  for (const auto& s :
       std::vector<std::shared_ptr<Page>>(sessions_.begin(), sessions_.end()))
    s->send(m);
}

}  // namespace kinespec::room
