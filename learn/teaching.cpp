#include "teaching.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <nlohmann/json.hpp>

#include "stream/atomic_file.hpp"
#include "stream/json_text.hpp"
#include "stream/log.hpp"
#include "stream/text.hpp"
#include "stream/wire.hpp"

namespace kinespec::learn {

using namespace kinespec::stream;  // (the wire, its value types, files)

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

/// A stream with this many descriptions kept is where a sender inventing stream ids stops
/// growing the session's memory: descriptions of further streams are not kept.
constexpr std::size_t kMaxDescribedStreams = 4096;

std::string utc_stamp() {
  const std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char b[32];
  std::strftime(b, sizeof b, "%Y%m%dT%H%M%SZ", &tm);
  return b;
}

/// DIR/session-STAMP (with _2, _3, ... when a session of that second exists).
std::string new_session_stem(const std::string& dir) {
  const std::string base = (fs::path(dir) / ("session-" + utc_stamp())).string();
  std::string stem = base;
  for (int k = 2; fs::exists(stem + ".kspec") || fs::exists(stem + ".ranges.tsv"); ++k)
    stem = base + "_" + std::to_string(k);  // sorts after base
  return stem;
}

std::string make_dir(const std::string& dir) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec || !fs::is_directory(dir))
    throw std::runtime_error("teaching folder " + dir + ": cannot create it: " + ec.message());
  return dir;
}

/// Seconds with microseconds, rounded down (start) or up (end), so that a range written to
/// the ranges file holds exactly the frames received in [first, last].
std::string micros_text(double s, bool up) {
  const double us = up ? std::ceil(s * 1e6) : std::floor(s * 1e6);
  char b[48];
  std::snprintf(b, sizeof b, "%.6f", us / 1e6);
  return b;
}

std::string range_line(const Example& e) {
  return e.stream + "\t" + micros_text(e.start_s, false) + "\t" + micros_text(e.end_s, true) +
         "\t" + e.label + "\n";
}

constexpr const char* kRangesHeader = "stream\tstart\tend\tlabel\n";

void write_file(const std::string& path, const std::string& text, std::ios::openmode mode) {
  // (appends and a new session's header; the whole file is replaced atomically: write_ranges)
  std::ofstream out(path, mode);
  out << text;
  out.flush();
  if (!out) throw std::runtime_error(path + ": cannot write");
}

json example_json(const Example& e) {
  return {{"stream", e.stream},
          {"label", e.label},
          {"start_s", e.start_s},
          {"end_s", e.end_s},
          {"frames", e.frames}};
}

}  // namespace

TeachingSession::TeachingSession(std::string dir)
    : dir_(make_dir(dir)),
      recording_path_(new_session_stem(dir_) + ".kspec"),
      ranges_path_(fs::path(recording_path_).replace_extension(".ranges.tsv").string()),
      writer_(recording_path_) {
  write_file(ranges_path_, kRangesHeader, std::ios::binary | std::ios::trunc);
}

double TeachingSession::seconds_since_t0(std::uint64_t ns) const noexcept {
  return ns > t0_ ? double(ns - t0_) * 1e-9 : 0.0;
}

void TeachingSession::offer(std::string_view envelope, std::uint64_t receive_ns,
                            std::string_view id, bool description) {
  if (description) {
    if (id.empty()) return;
    auto it = last_description_.find(id);
    if (it == last_description_.end()) {
      if (last_description_.size() >= kMaxDescribedStreams) return;
      it = last_description_.emplace(std::string(id), std::string()).first;
    }
    if (it->second == envelope) return;  // a repeat
    it->second.assign(envelope);
  } else {
    if (open_.empty()) return;
    const auto it = open_.find(id);
    if (it == open_.end()) return;
    Open& o = it->second;
    if (!o.first_ns) o.first_ns = receive_ns;
    o.last_ns = receive_ns;
    ++o.example.frames;
  }
  if (!t0_) t0_ = receive_ns;
  writer_.add(receive_ns, envelope);
}

void TeachingSession::flush() noexcept {
  if (writer_.bytes() == writer_.bytes_written()) return;  // nothing kept since the last
  try {
    writer_.flush();
    if (!error_.empty()) log(LogLevel::warn, "teaching: " + recording_path_ + " written again");
    error_.clear();
  } catch (const std::exception& e) {
    (void)writer_.discard();
    for (auto& [id, o] : open_) o.damaged = true;
    if (error_.empty())
      log(LogLevel::error, std::string("teaching: ") + e.what() +
                               "; the examples open now are not kept (the analysis goes on)");
    error_ = e.what();
  }
}

void TeachingSession::start(const std::string& stream, const std::string& label) {
  if (!valid_stream_id(stream))
    throw std::runtime_error("'" + printable(stream) + "' is no stream id");
  if (const auto why = label_problem(label); !why.empty()) throw std::runtime_error(why);
  if (const auto it = open_.find(stream); it != open_.end())
    throw std::runtime_error("an example of " + it->second.example.label + " is open on " + stream +
                             " already (stop it first)");
  if (!last_description_.count(stream))
    throw std::runtime_error("no description of stream " + stream +
                             " has arrived since the node started teaching (its sender "
                             "resends one every second or so: try again, or check the name)");
  Open o;
  o.example.stream = stream;
  o.example.label = label;
  o.opened_ns = now_ns();
  open_.emplace(stream, std::move(o));
}

Example TeachingSession::stop(const std::string& stream) {
  const auto it = open_.find(stream);
  if (it == open_.end()) throw std::runtime_error("no example is open on " + printable(stream));
  Open o = std::move(it->second);
  open_.erase(it);
  Example& e = o.example;
  if (o.damaged)
    throw std::runtime_error("the example of " + e.label + " on " + stream +
                             " is not kept: the session recording failed meanwhile (" + error_ +
                             ")");
  if (!e.frames)
    throw std::runtime_error("no frame of " + stream + " arrived during the example of " + e.label +
                             ": nothing kept");
  e.start_s = seconds_since_t0(o.first_ns);
  e.end_s = seconds_since_t0(o.last_ns);
  if (!(e.end_s > e.start_s)) e.end_s = e.start_s + 1e-6;  // one frame: a range still
  flush();  // the frames before the line that names them
  if (!error_.empty())
    throw std::runtime_error("the example of " + e.label + " on " + stream +
                             " is not kept: the session recording failed (" + error_ + ")");
  append_range(e);
  examples_.push_back(e);
  return e;
}

Example TeachingSession::undo() {
  if (examples_.empty()) throw std::runtime_error("this session has no example to forget");
  Example e = examples_.back();
  examples_.pop_back();
  try {
    write_ranges();
  } catch (...) {
    examples_.push_back(e);
    throw;
  }
  return e;
}

void TeachingSession::append_range(const Example& e) const {
  write_file(ranges_path_, range_line(e), std::ios::binary | std::ios::app);
}

void TeachingSession::write_ranges() const {
  std::string text = kRangesHeader;
  for (const auto& e : examples_) text += range_line(e);
  write_file_atomically(ranges_path_, text);
}

std::string TeachingSession::state_json(std::uint64_t now) const {
  json open = json::array(), examples = json::array(), labels = json::object();
  for (const auto& [id, o] : open_)
    open.push_back({{"stream", id},
                    {"label", o.example.label},
                    {"frames", o.example.frames},
                    {"seconds", now > o.opened_ns ? double(now - o.opened_ns) * 1e-9 : 0.0}});
  for (const auto& e : examples_) examples.push_back(example_json(e));
  // every session's examples in the folder: what training will read
  for (const auto& entry : fs::directory_iterator(dir_)) {
    const std::string name = entry.path().filename().string();
    if (!name.ends_with(".ranges.tsv")) continue;
    try {
      for (const auto& r : read_ranges(entry.path().string())) {
        json& l = labels[r.label];
        if (l.is_null()) l = {{"examples", 0}, {"seconds", 0.0}};
        l["examples"] = l["examples"].get<int>() + 1;
        l["seconds"] = l["seconds"].get<double>() + (r.end_s - r.start_s);
      }
    } catch (const std::exception& e) {
      labels["(unreadable)"] = e.what();
    }
  }
  return json_text(json{{"dir", dir_},
                        {"recording", recording_path_},
                        {"open", open},
                        {"examples", examples},
                        {"labels", labels}});
}

ModelOptions few_shot_options(const PipelineSettings& settings) {
  ModelOptions o;
  o.settings = settings;
  o.parts = {dsp::EmbeddingPart::features,    dsp::EmbeddingPart::speed_shape,
             dsp::EmbeddingPart::travel_dir,  dsp::EmbeddingPart::travel,
             dsp::EmbeddingPart::swing_shape, dsp::EmbeddingPart::travel_spread,
             dsp::EmbeddingPart::accel_shape, dsp::EmbeddingPart::travel_pace,
             dsp::EmbeddingPart::twist,       dsp::EmbeddingPart::tilt_swing};
  o.part_weights = {{dsp::EmbeddingPart::swing_shape, 0.3}, {dsp::EmbeddingPart::twist, 0.5}};
  o.false_unknown = 0.05;
  return o;
}

std::size_t most_takes_per_category(const std::vector<LabelledWindows>& clips) {
  std::map<std::string, std::set<std::string>> takes;
  for (const auto& c : clips) takes[c.category].insert(c.take);
  std::size_t most = 0;
  for (const auto& [category, t] : takes) most = std::max(most, t.size());
  return most;
}

bool use_few_shot_options_if_few(ModelOptions& o, const std::vector<LabelledWindows>& clips) {
  if (clips.empty() || most_takes_per_category(clips) > kFewExamples) return false;
  const ModelOptions f = few_shot_options(o.settings);
  o.parts = f.parts;
  o.part_weights = f.part_weights;
  o.false_unknown = f.false_unknown;
  return true;
}

TaughtModel train_from_folder(const std::string& dir, const ModelOptions& options) {
  const auto t_start = std::chrono::steady_clock::now();
  std::vector<fs::path> recordings;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.is_regular_file() && e.path().extension() == ".kspec") recordings.push_back(e.path());
  std::sort(recordings.begin(), recordings.end());
  AnalyzerCache analyzers(options.settings.weights);
  const dsp::PartMask parts = dsp::PartMask::of(options.parts);
  std::vector<LabelledWindows> clips;
  for (const auto& r : recordings) {
    fs::path ranges = r;
    ranges.replace_extension(".ranges.tsv");
    if (!fs::exists(ranges)) continue;
    auto rs = read_ranges(ranges.string());
    if (rs.empty()) continue;
    for (auto& lw : stream_recorded_ranges(r.string(), rs, options.settings, analyzers, parts))
      clips.push_back(std::move(lw));
  }
  std::map<std::string, int> per_label;
  for (const auto& c : clips) ++per_label[c.category];
  if (per_label.size() < 2) {
    std::string taught;
    for (const auto& [l, n] : per_label)
      taught += l + " (" + std::to_string(n) + (n == 1 ? " example)" : " examples)");
    throw std::runtime_error("two movements at least are needed to train; " + dir + " has " +
                             (taught.empty() ? std::string("none") : taught));
  }
  Model m = train_model(clips, options);
  m.trained_with = "taught live in " + dir;
  std::string path;
  for (int n = 1;; ++n) {
    path = (fs::path(dir) / ("taught-" + std::to_string(n) + ".json")).string();
    if (!fs::exists(path)) break;
  }
  m.save(path);
  TaughtModel out{Model::load(path), path, clips.size(), 0};
  out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
  return out;
}

}  // namespace kinespec::learn
