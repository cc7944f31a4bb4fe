#include "model.hpp"

#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <stdexcept>

namespace kinespec::stream {

using nlohmann::json;

namespace {
const std::string kFormat = "kinespec-model/1";
const std::string kEmpty, kStill = "still", kUnknown = "unknown";
}  // namespace

Model Model::load(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path + ": cannot open model file");
  json j;
  try {
    in >> j;
  } catch (const json::exception& e) {
    throw std::runtime_error(path + ": not valid JSON: " + e.what());
  }
  try {
    if (j.at("format").get<std::string>() != kFormat)
      throw std::runtime_error("format is '" + j.at("format").get<std::string>() + "', expected '" +
                               kFormat + "'");
    Model m;
    const json& s = j.at("settings");
    m.settings.filter = dsp::parse_filter_kind(s.at("filter").get<std::string>());
    m.settings.order = s.at("order").get<int>();
    m.settings.cutoff_hz = s.at("cutoff_hz").get<double>();
    m.settings.ripple_db = s.at("ripple_db").get<double>();
    m.settings.window_s = s.at("window_s").get<double>();
    m.settings.hop_frames = s.at("hop_frames").get<unsigned>();
    m.settings.weights.k1 = s.at("k1").get<double>();
    m.settings.weights.k2 = s.at("k2").get<double>();
    m.settings.min_fill = s.at("min_fill").get<double>();
    m.settings.validate();
    m.unknown_factor = j.at("unknown_factor").get<double>();
    m.still_speed = j.at("still_speed").get<double>();
    m.min_spread = j.at("min_spread").get<double>();
    if (!(m.unknown_factor > 0) || !(m.still_speed >= 0) || !(m.min_spread >= 0))
      throw std::runtime_error("unknown_factor must be > 0, still_speed and min_spread >= 0");
    for (const json& c : j.at("categories")) {
      dsp::Category cat;
      cat.name = c.at("name").get<std::string>();
      const auto xy = c.at("centroid").get<std::vector<double>>();
      if (xy.size() != 2)
        throw std::runtime_error("category '" + cat.name + "': centroid needs [q1, qc]");
      cat.centroid = {xy[0], xy[1]};
      cat.spread = c.at("spread").get<double>();
      cat.count = c.at("count").get<std::size_t>();
      if (cat.name.empty() || cat.name == kStill || cat.name == kUnknown)
        throw std::runtime_error("category name '" + cat.name + "' is reserved or empty");
      m.categories.push_back(cat);
    }
    if (m.categories.empty()) throw std::runtime_error("no categories");
    (void)m.classifier();  // validates centroids and spreads
    if (j.contains("clips")) m.clips = j.at("clips").get<std::vector<std::string>>();
    if (j.contains("trained_with")) m.trained_with = j.at("trained_with").get<std::string>();
    return m;
  } catch (const json::exception& e) {
    throw std::runtime_error(path + ": " + e.what());
  } catch (const std::exception& e) {
    throw std::runtime_error(path + ": " + e.what());
  }
}

void Model::save(const std::string& path) const {
  json cats = json::array();
  for (const auto& c : categories)
    cats.push_back({{"name", c.name},
                    {"centroid", {c.centroid.x(), c.centroid.y()}},
                    {"spread", c.spread},
                    {"count", c.count}});
  const json j{
      {"format", kFormat},
      {"settings",
       {{"filter", dsp::to_string(settings.filter)},
        {"order", settings.order},
        {"cutoff_hz", settings.cutoff_hz},
        {"ripple_db", settings.ripple_db},
        {"window_s", settings.window_s},
        {"hop_frames", settings.hop_frames},
        {"k1", settings.weights.k1},
        {"k2", settings.weights.k2},
        {"min_fill", settings.min_fill}}},
      {"unknown_factor", unknown_factor},
      {"still_speed", still_speed},
      {"min_spread", min_spread},
      {"categories", cats},
      {"clips", clips},
      {"trained_with", trained_with},
  };
  std::ofstream out(path);
  if (!out) throw std::runtime_error(path + ": cannot write");
  out << j.dump(2) << "\n";
  if (!out) throw std::runtime_error(path + ": write failed");
}

std::string Model::mismatch(const PipelineSettings& s) const {
  std::ostringstream os;
  const PipelineSettings& m = settings;
  auto diff = [&](const char* what, auto mine, auto theirs) {
    os << (os.tellp() > 0 ? "; " : "") << what << " is " << mine << " here but " << theirs
       << " in the model";
  };
  if (s.filter != m.filter) diff("filter", dsp::to_string(s.filter), dsp::to_string(m.filter));
  if (s.order != m.order) diff("order", s.order, m.order);
  if (s.cutoff_hz != m.cutoff_hz) diff("cutoff_hz", s.cutoff_hz, m.cutoff_hz);
  if (s.filter == dsp::FilterKind::chebyshev1 && s.ripple_db != m.ripple_db)
    diff("ripple_db", s.ripple_db, m.ripple_db);
  if (s.window_s != m.window_s) diff("window_s", s.window_s, m.window_s);
  if (s.weights.k1 != m.weights.k1) diff("k1", s.weights.k1, m.weights.k1);
  if (s.weights.k2 != m.weights.k2) diff("k2", s.weights.k2, m.weights.k2);
  return os.str();
}

const std::string& label_point(const Model& m, const dsp::NearestCentroid& nc,
                               const PipelineOutput& out, double min_fill,
                               std::vector<double>& distances, int* nearest) {
  const int i = nc.classify(Eigen::Vector2d(out.features.q1, out.features.qc), distances);
  if (nearest) *nearest = i;
  if (out.fill + 1e-12 < min_fill) return kEmpty;
  if (out.mean_speed < m.still_speed || !std::isfinite(out.features.q1) ||
      !std::isfinite(out.features.qc))
    return kStill;
  if (i < 0) return kUnknown;
  const auto& cat = m.categories[std::size_t(i)];
  if (distances[std::size_t(i)] > m.unknown_factor * std::max(cat.spread, m.min_spread))
    return kUnknown;
  return cat.name;
}

}  // namespace kinespec::stream
