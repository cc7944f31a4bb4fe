#include "model.hpp"

#include <sodium.h>

#include <cctype>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <stdexcept>

#include "stream/atomic_file.hpp"
#include "stream/json_text.hpp"
#include "stream/text.hpp"

namespace kinespec::learn {

using namespace kinespec::stream;  // (the wire, its value types, files)

using nlohmann::json;

namespace {
const std::string kFormat = "kinespec-model/2";
const std::string kEmpty, kStill = "still", kUnknown = "unknown";

json matrix_json(const Eigen::MatrixXd& m) {
  json rows = json::array();
  for (Eigen::Index r = 0; r < m.rows(); ++r) {
    std::vector<double> row(std::size_t(m.cols()));
    for (Eigen::Index c = 0; c < m.cols(); ++c) row[std::size_t(c)] = m(r, c);
    rows.push_back(row);
  }
  return rows;
}
Eigen::MatrixXd matrix_from(const json& j, const char* what) {
  const auto rows = j.get<std::vector<std::vector<double>>>();
  if (rows.empty() || rows[0].empty()) throw std::runtime_error(std::string(what) + " is empty");
  Eigen::MatrixXd m(Eigen::Index(rows.size()), Eigen::Index(rows[0].size()));
  for (std::size_t r = 0; r < rows.size(); ++r) {
    if (rows[r].size() != rows[0].size())
      throw std::runtime_error(std::string(what) + ": rows of different lengths");
    for (std::size_t c = 0; c < rows[r].size(); ++c)
      m(Eigen::Index(r), Eigen::Index(c)) = rows[r][c];
  }
  return m;
}
Eigen::VectorXd vector_from(const json& j) {
  const auto v = j.get<std::vector<double>>();
  return Eigen::Map<const Eigen::VectorXd>(v.data(), Eigen::Index(v.size()));
}
std::vector<double> to_std(const Eigen::VectorXd& v) { return {v.data(), v.data() + v.size()}; }
}  // namespace

const std::string& Model::class_name(int cls) const noexcept {
  if (cls < 0) return kEmpty;
  if (cls == still_class()) return kStill;
  if (cls == unknown_class()) return kUnknown;
  return classifier.names[std::size_t(cls)];
}

std::string Model::read_file(const std::string& path) {
  std::error_code ec;
  const auto size = std::filesystem::file_size(path, ec);
  if (!ec && size > kMaxModelBytes)
    throw std::runtime_error(path + ": " + std::to_string(size >> 20) + " MiB, over the " +
                             std::to_string(kMaxModelBytes >> 20) + " MiB a model file may be");
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error(path + ": cannot open model file");
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

Model Model::load(const std::string& path) { return parse(read_file(path), path); }

namespace {
/// The file's name and 8 bytes of BLAKE2b of its text, in hex.
std::string model_id(std::string_view text, const std::string& name) {
  if (sodium_init() < 0) throw std::runtime_error("libsodium cannot start");
  unsigned char h[8];
  crypto_generichash(h, sizeof h, reinterpret_cast<const unsigned char*>(text.data()), text.size(),
                     nullptr, 0);
  static const char* hex = "0123456789abcdef";
  // the file's name as the client sent it: only its plain characters (an id is published in
  // every update: a byte that is not text there would make the subscribers' parsers refuse it)
  std::string id;
  for (const char c : std::filesystem::path(name).stem().string().substr(0, 64))
    id += std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-' || c == '.' ? c : '_';
  if (id.empty()) id = "model";
  id += ":";
  for (unsigned char b : h) {
    id += hex[b >> 4];
    id += hex[b & 15];
  }
  return id;
}
}  // namespace

std::string label_problem(std::string_view label) {
  if (label.empty()) return "an empty label cannot name a category";
  if (auto why = name_problem(label, "the movement name", kMaxLabelBytes); !why.empty())
    return why;
  const char* why = nullptr;
  if (label == "still" || label == "unknown")
    why = "the labeller's own name for a window";
  else if (label.find('/') != std::string_view::npos)
    why = "it holds '/'";
  if (!why) return "";
  return "'" + printable(label) + "' cannot name a category: " + why;
}

namespace {

void check_format(const json& j) {
  const std::string format = j.at("format").get<std::string>();
  if (format == "kinespec-model/1")
    throw std::runtime_error(
        "format is 'kinespec-model/1', a (q1, qc)-only model of an older kinespec; this one "
        "reads '" +
        std::string(kFormat) + "': retrain it with `kinespec train`");
  if (format != kFormat)
    throw std::runtime_error("format is '" + format + "', expected '" + kFormat + "'");
}

/// The labelling rules: 'still', 'unknown', the smoothing, the embedding and its weights.
void read_rules(const json& j, Model& m) {
  m.unknown_factor = j.at("unknown_factor").get<double>();
  m.still_speed = j.at("still_speed").get<double>();
  m.still_spread = j.at("still_spread").get<double>();
  m.min_spread = j.at("min_spread").get<double>();
  m.false_unknown = j.value("false_unknown", 0.0);  // (models before it: the spread rule)
  if (!(m.false_unknown >= 0 && m.false_unknown < 1))
    throw std::runtime_error("false_unknown must be in [0, 1)");
  if (!(m.unknown_factor > 0) || !(m.still_speed >= 0) || !(m.min_spread >= 0) ||
      !(m.still_spread >= 0))
    throw std::runtime_error(
        "unknown_factor must be > 0, still_speed, still_spread and min_spread >= 0");
  const json& sm = j.at("smoothing");
  m.smoothing.time_constant_s = sm.at("time_constant_s").get<double>();
  m.smoothing.lead = sm.at("lead").get<double>();
  m.smoothing.hold_s = sm.at("hold_s").get<double>();
  m.smoothing.validate();
  m.parts = dsp::parse_embedding_parts(j.at("embedding").get<std::string>());
  m.part_weights = dsp::parse_part_weights(j.value("part_weights", std::string()));
  if (const auto part = dsp::unheld_weight(m.parts, m.part_weights))
    throw std::runtime_error("part_weights weighs '" + std::string(dsp::to_string(*part)) +
                             "', which the embedding does not hold");
}

/// The classifier, its cost bounded before its matrices are read (kMaxCategories; the
/// projection's shape: EmbeddingClassifier::validate).
void read_classifier(const json& c, Model& m) {
  auto& k = m.classifier;
  m.lda = c.at("lda").get<bool>();
  m.shrinkage = c.at("shrinkage").get<double>();
  k.names = c.at("categories").get<std::vector<std::string>>();
  if (k.names.size() > kMaxCategories)
    throw std::runtime_error(std::to_string(k.names.size()) + " categories, over the " +
                             std::to_string(kMaxCategories) + " a model may have");
  for (const auto& n : k.names)
    if (const auto why = label_problem(n); !why.empty()) throw std::runtime_error("category: " + why);
  k.indices = dsp::embedding_indices(m.parts);
  k.mean = vector_from(c.at("mean"));
  k.scale = vector_from(c.at("scale"));
  k.projection = matrix_from(c.at("projection"), "projection");
  k.centroids = matrix_from(c.at("centroids"), "centroids");
  k.spreads = vector_from(c.at("spreads"));
  k.counts = c.at("counts").get<std::vector<std::size_t>>();
  k.within_var = c.at("within_var").get<double>();
  k.held_out_radius = c.value("held_out_radius", 0.0);
  k.held_out_windows = c.value("held_out_windows", std::size_t(0));
  k.validate(dsp::kEmbeddingDims);
}

/// What the model says of itself: the plane's centroids, the bodies it saw, its clips.
void read_description(const json& j, Model& m) {
  if (j.contains("feature_centroids") && !j.at("feature_centroids").empty()) {  // (save's [])
    m.feature_centroids = j.at("feature_centroids").get<std::vector<std::array<double, 2>>>();
    if (m.feature_centroids.size() != m.categories())
      throw std::runtime_error("feature_centroids needs one [q1, qc] per category");
  }
  if (j.contains("skeleton_proportions") && !j.at("skeleton_proportions").empty()) {
    m.proportion_range = j.at("skeleton_proportions").get<std::vector<std::array<double, 2>>>();
    if (m.proportion_range.size() != dsp::kSegments)
      throw std::runtime_error("skeleton_proportions needs one [min, max] per segment (" +
                               std::to_string(dsp::kSegments) + ")");
    for (const auto& [lo, hi] : m.proportion_range)
      if (!(lo >= 0 && lo <= hi && std::isfinite(hi)))
        throw std::runtime_error("skeleton_proportions: [min, max] with 0 <= min <= max");
  }
  if (j.contains("clips")) m.clips = j.at("clips").get<std::vector<std::string>>();
  if (j.contains("trained_with")) m.trained_with = j.at("trained_with").get<std::string>();
}

}  // namespace

Model Model::parse(std::string_view text, const std::string& path) {
  json j;
  try {
    j = json::parse(text);
  } catch (const json::exception& e) {
    throw std::runtime_error(path + ": not valid JSON: " + e.what());
  }
  try {
    check_format(j);
    Model m;
    m.settings = stream::settings_from_json(j.at("settings"));
    read_rules(j, m);
    read_classifier(j.at("classifier"), m);
    read_description(j, m);
    m.id = model_id(text, path);
    return m;
  } catch (const json::exception& e) {
    throw std::runtime_error(path + ": " + e.what());
  } catch (const std::exception& e) {
    throw std::runtime_error(path + ": " + e.what());
  }
}

void Model::save(const std::string& path) const {
  const auto& k = classifier;
  const json j{
      {"format", kFormat},
      {"settings", settings},
      {"embedding", dsp::to_string(parts)},
      {"part_weights", dsp::to_string(part_weights)},
      {"unknown_factor", unknown_factor},
      {"still_speed", still_speed},
      {"still_spread", still_spread},
      {"min_spread", min_spread},
      {"false_unknown", false_unknown},
      {"smoothing",
       {{"time_constant_s", smoothing.time_constant_s},
        {"lead", smoothing.lead},
        {"hold_s", smoothing.hold_s}}},
      {"classifier",
       {{"lda", lda},
        {"shrinkage", shrinkage},
        {"categories", k.names},
        {"counts", k.counts},
        {"spreads", to_std(k.spreads)},
        {"within_var", k.within_var},
        {"held_out_radius", k.held_out_radius},
        {"held_out_windows", k.held_out_windows},
        {"mean", to_std(k.mean)},
        {"scale", to_std(k.scale)},
        {"projection", matrix_json(k.projection)},
        {"centroids", matrix_json(k.centroids)}}},
      {"feature_centroids", feature_centroids},
      {"skeleton_proportions", proportion_range},
      {"clips", clips},
      {"trained_with", trained_with},
  };
  write_file_atomically(path, json_text(j, 1) + "\n");
}

std::string Model::unlike_skeleton(const Proportions& p) const {
  std::string out;
  if (proportion_range.size() != dsp::kSegments) return out;
  char buf[160];
  for (std::size_t s = 0; s < dsp::kSegments; ++s) {
    const auto [lo, hi] = proportion_range[s];
    if (p[s] >= lo / kProportionSlack && p[s] <= hi * kProportionSlack) continue;
    std::snprintf(buf, sizeof buf, "%s%s %.2f of the body height, the model's skeletons %.2f-%.2f",
                  out.empty() ? "" : "; ", dsp::kSegmentNames[s], p[s], lo, hi);
    out += buf;
  }
  return out;
}

std::string Model::mismatch(const PipelineSettings& s) const {
  return stream::differences(s, settings);
}

bool is_still(double mean_speed, double posture_spread, const dsp::Features& f, double still_speed,
              double still_spread) noexcept {
  return mean_speed < still_speed || posture_spread < still_spread || !std::isfinite(f.q1) ||
         !std::isfinite(f.qc);
}

Labeller::Labeller(const Model& model, double update_interval_s)
    : model_(&model),
      distances_(model.categories(), 0.0),
      posterior_(model.categories(), 0.0),
      classes_(model.categories() + 2, 0.0),
      smoother_(model.categories() + 2, model.smoothing, update_interval_s) {
  scratch_ = model.classifier.make_scratch();
  result_.distances = distances_;
  const auto& k = model.classifier;
  for (std::size_t c = 0; c < model.categories(); ++c)
    unknown_radius_.push_back(
        model.false_unknown > 0 && k.held_out_radius > 0
            ? std::max(k.held_out_radius, model.min_spread)
            : model.unknown_factor *
                  std::max({k.spreads[Eigen::Index(c)], k.pooled_spread(), model.min_spread}));
}

const WindowLabel& Labeller::label(const PipelineOutput& out) noexcept {
  const Model& m = *model_;
  WindowLabel& r = result_;
  if (!out.update) return r;  // no new window: the labels stand
  const int nearest = m.classifier.classify(out.embedding, scratch_, distances_);
  r.raw_confidence = 0;
  if (!full_enough(out.fill, m.settings.min_fill)) {
    smoother_.reset();
    r.raw = r.smoothed = r.runner_up = -1;
    r.confidence = 0;
    return r;
  }
  std::fill(classes_.begin(), classes_.end(), 0.0);
  if (is_still(out.mean_speed, out.posture_spread, out.features, m.still_speed, m.still_spread)) {
    r.raw = m.still_class();
  } else if (nearest < 0 ||
             distances_[std::size_t(nearest)] > unknown_radius_[std::size_t(nearest)]) {
    r.raw = m.unknown_class();
  } else {
    r.raw = nearest;
  }
  if (r.raw == nearest) {
    m.classifier.posterior(distances_, posterior_);
    std::copy(posterior_.begin(), posterior_.end(), classes_.begin());
    r.raw_confidence = posterior_[std::size_t(nearest)];
  } else {
    classes_[std::size_t(r.raw)] = 1.0;
  }
  r.smoothed = smoother_.push(classes_, out.fill < 1);  // a filling window holds the last one
  r.runner_up = smoother_.runner_up();
  r.confidence = smoother_.evidence()[std::size_t(r.smoothed)];
  return r;
}

}  // namespace kinespec::learn
