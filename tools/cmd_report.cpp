// kinespec report: what happened when in a recorded rehearsal. See kReportUsage.
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>

#include "commands.hpp"
#include "resources.hpp"
#include "room/update_json.hpp"
#include "stream/atomic_file.hpp"
#include "stream/json_text.hpp"
#include "learn/report.hpp"
#include "stream/text.hpp"

namespace kinespec::tools {

const std::string kReportUsage =
    R"(usage: kinespec report RECORDING -o DIR [--model FILE]

After the rehearsal: every performer's sessions in RECORDING (kinespec record, node --record, a
teaching session's .kspec) streamed and labelled exactly as the node does, with the model the
node used (--model, default the shipped one; its pipeline settings with it). Writes
  DIR/report.md     per performer: time spent in each label, q1 and qc level (mean) and spread
                    (standard deviation) while it held, and the timeline figure
  DIR/timeline.svg  one row per performer, each label a coloured band, time in seconds from
                    the recording's first record (as a ranges file counts it: a stretch seen
                    here can be written there as an example to teach)
  DIR/report.json   the same figures for other tools
Sessions that cannot be labelled (no description recorded, a skeleton no profile matches) and
damaged records are listed in the report and on stderr; the rest is reported.
)";

namespace {

const char* const kPalette[] = {"#4fc3f7", "#ffb74d", "#81c784", "#e57373", "#ba68c8", "#fff176",
                                "#4db6ac", "#f06292", "#aed581", "#7986cb", "#ff8a65", "#90a4ae"};

std::string fixed(double v, int digits) {
  if (!std::isfinite(v)) return "-";
  char b[48];
  std::snprintf(b, sizeof b, "%.*f", digits, v);
  return b;
}

std::string xml_escape(const std::string& text) {
  const std::string s = stream::printable(text, 256);  // (no control character, UTF-8 only)
  std::string o;
  for (const char c : s) {
    switch (c) {
      case '&':
        o += "&amp;";
        break;
      case '<':
        o += "&lt;";
        break;
      case '>':
        o += "&gt;";
        break;
      case '"':
        o += "&quot;";
        break;
      default:
        o += c;
    }
  }
  return o;
}

/// Text for the Markdown page: printable (text.hpp), Markdown's marks escaped, and the
/// characters of HTML written as entities (a Markdown viewer renders HTML: a movement named
/// "<script>" must show as its name).
std::string md_escape(const std::string& text) {
  const std::string s = stream::printable(text, 256);
  std::string o;
  for (const char c : s) {
    if (c == '<')
      o += "&lt;";
    else if (c == '>')
      o += "&gt;";
    else if (c == '&')
      o += "&amp;";
    else {
      if (std::string_view("|*_`\\[]#!~").find(c) != std::string_view::npos) o += '\\';
      o += c;
    }
  }
  return o;
}

/// One colour per label in order of appearance; still and unknown grey.
class Colours {
 public:
  std::string of(const std::string& label) {
    if (label == "still") return "#5f6b76";
    if (label == "unknown") return "#3a434c";
    auto [it, fresh] = map_.try_emplace(label, kPalette[map_.size() % std::size(kPalette)]);
    return it->second;
  }
  const std::map<std::string, std::string>& all() const { return map_; }

 private:
  std::map<std::string, std::string> map_;
};

std::string timeline_svg(const learn::RecordingReport& r, Colours& colours) {
  const double left = 130, right = 20, top = 30, row = 26, width = 1000;
  const double plot_w = width - left - right;
  const double span = std::max(r.duration_s, 1.0);
  const double height = top + row * double(r.performers.size()) + 60;
  std::ostringstream s;
  s << "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" << width << "\" height=\"" << height
    << "\" font-family=\"sans-serif\" font-size=\"12\">\n"
    << "<rect width=\"100%\" height=\"100%\" fill=\"#ffffff\"/>\n"
    << "<text x=\"" << left << "\" y=\"18\" font-size=\"13\">labels over time: "
    << xml_escape(std::filesystem::path(r.recording).filename().string()) << ", model "
    << xml_escape(r.model) << "</text>\n";
  const auto x = [&](double t) { return left + plot_w * t / span; };
  for (std::size_t i = 0; i < r.performers.size(); ++i) {
    const auto& p = r.performers[i];
    const double y = top + row * double(i);
    s << "<text x=\"" << left - 8 << "\" y=\"" << y + row * 0.62 << "\" text-anchor=\"end\">"
      << xml_escape(p.stream) << "</text>\n";
    for (std::size_t k = 0; k < p.spans.size(); ++k) {
      const auto& b = p.spans[k];
      // a band lasts until the next begins (its last update stands until then)
      const double end = k + 1 < p.spans.size() ? p.spans[k + 1].start_s : b.end_s;
      s << "<rect x=\"" << fixed(x(b.start_s), 2) << "\" y=\"" << y + 3 << "\" width=\""
        << fixed(std::max(0.5, x(end) - x(b.start_s)), 2) << "\" height=\"" << row - 6
        << "\" fill=\"" << colours.of(b.label) << "\"><title>" << xml_escape(b.label) << " "
        << fixed(b.start_s, 1) << "-" << fixed(end, 1) << " s</title></rect>\n";
    }
  }
  // the time axis: about 10 ticks at a round step
  const double raw = span / 10, mag = std::pow(10.0, std::floor(std::log10(raw)));
  const double step = raw / mag < 2 ? 2 * mag : raw / mag < 5 ? 5 * mag : 10 * mag;
  const double axis_y = top + row * double(r.performers.size()) + 4;
  s << "<line x1=\"" << left << "\" y1=\"" << axis_y << "\" x2=\"" << left + plot_w << "\" y2=\""
    << axis_y << "\" stroke=\"#555\"/>\n";
  for (double t = 0; t <= span + 1e-9; t += step)
    s << "<text x=\"" << fixed(x(t), 1) << "\" y=\"" << axis_y + 14 << "\" text-anchor=\"middle\">"
      << fixed(t, step < 1 ? 1 : 0) << "</text>\n";
  s << "<text x=\"" << left + plot_w << "\" y=\"" << axis_y + 28
    << "\" text-anchor=\"end\">seconds from the recording's first record</text>\n";
  double lx = left;
  std::map<std::string, bool> shown;
  for (const auto& p : r.performers)
    for (const auto& l : p.labels) {
      if (shown[l.label]) continue;
      shown[l.label] = true;
      s << "<rect x=\"" << lx << "\" y=\"" << axis_y + 36 << "\" width=\"12\" height=\"12\" fill=\""
        << colours.of(l.label) << "\"/><text x=\"" << lx + 16 << "\" y=\"" << axis_y + 46 << "\">"
        << xml_escape(l.label) << "</text>\n";
      lx += 30 + 7.0 * double(l.label.size());
    }
  s << "</svg>\n";
  return s.str();
}

std::string markdown(const learn::RecordingReport& r) {
  std::ostringstream s;
  s << "# Rehearsal report: " << md_escape(std::filesystem::path(r.recording).filename().string())
    << "\n\n"
    << "Recording " << md_escape(r.recording) << ", " << fixed(r.duration_s, 1) << " s, "
    << r.performers.size() << " performer session" << (r.performers.size() == 1 ? "" : "s")
    << "; labelled with model " << md_escape(r.model)
    << " as the node labels (smoothed labels, windows full enough). Times in seconds "
    << "from the recording's first record; level = mean, spread = standard deviation of q1 "
       "(intensity) and qc (complexity) over the updates of that label.\n\n"
    << "![labels over time](timeline.svg)\n\n";
  for (const auto& p : r.performers) {
    s << "## " << md_escape(p.stream) << " (session " << p.session << ")\n\n"
      << fixed(p.start_s, 1) << " to " << fixed(p.end_s, 1) << " s; " << p.updates
      << " labelled updates, " << p.spans.size() << " stretch" << (p.spans.size() == 1 ? "" : "es")
      << " of one label.\n\n"
      << "| label | time (s) | share | q1 level | q1 spread | qc level | qc spread |\n"
      << "|---|---:|---:|---:|---:|---:|---:|\n";
    double total = 0;
    for (const auto& l : p.labels) total += l.seconds;
    for (const auto& l : p.labels)
      s << "| " << md_escape(l.label) << " | " << fixed(l.seconds, 1) << " | "
        << fixed(total > 0 ? 100 * l.seconds / total : 0, 0) << "% | " << fixed(l.q1.mean(), 2)
        << " | " << fixed(l.q1.sd(), 2) << " | " << fixed(l.qc.mean(), 2) << " | "
        << fixed(l.qc.sd(), 2) << " |\n";
    s << "\n";
  }
  if (!r.problems.empty()) {
    s << "## Not reported\n\n";
    for (const auto& p : r.problems) s << "- " << md_escape(p) << "\n";
  }
  return s.str();
}

nlohmann::json to_json(const learn::RecordingReport& r) {
  nlohmann::json ps = nlohmann::json::array();
  for (const auto& p : r.performers) {
    nlohmann::json labels = nlohmann::json::array(), spans = nlohmann::json::array();
    for (const auto& l : p.labels)
      labels.push_back({{"label", l.label},
                        {"seconds", l.seconds},
                        {"updates", l.updates},
                        {"q1_mean", room::finite_or_null(l.q1.mean())},
                        {"q1_sd", room::finite_or_null(l.q1.sd())},
                        {"qc_mean", room::finite_or_null(l.qc.mean())},
                        {"qc_sd", room::finite_or_null(l.qc.sd())}});
    for (const auto& b : p.spans)
      spans.push_back({{"label", b.label}, {"start_s", b.start_s}, {"end_s", b.end_s}});
    ps.push_back({{"stream", p.stream},
                  {"session", p.session},
                  {"start_s", p.start_s},
                  {"end_s", p.end_s},
                  {"updates", p.updates},
                  {"labels", labels},
                  {"spans", spans}});
  }
  return {{"recording", r.recording},
          {"model", r.model},
          {"duration_s", r.duration_s},
          {"performers", ps},
          {"problems", r.problems}};
}

void write_text(const std::filesystem::path& p, const std::string& text) {
  stream::write_file_atomically(p.string(), text);
}

}  // namespace

int cmd_report(cli::Args& args) {
  args.alias("-o", "output");
  const std::string dir = args.required("output");
  const std::string model_path = args.value_or("model", default_model_path());
  const auto pos = args.positionals();
  if (pos.size() != 1) throw cli::UsageError("expected one RECORDING");
  const auto model = learn::Model::load(model_path);
  const auto report = learn::report_recording(pos[0], model);
  for (const auto& p : report.problems)
    std::fprintf(stderr, "kinespec report: %s\n", stream::printable(p, 4096).c_str());
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (!std::filesystem::is_directory(dir))
    throw std::runtime_error(dir + ": cannot create the report folder: " + ec.message());
  Colours colours;
  write_text(std::filesystem::path(dir) / "timeline.svg", timeline_svg(report, colours));
  write_text(std::filesystem::path(dir) / "report.md", markdown(report));
  write_text(std::filesystem::path(dir) / "report.json", stream::json_text(to_json(report), 1) + "\n");
  std::printf("%s: %zu performer sessions, %.1f s; report in %s/report.md\n", pos[0].c_str(),
              report.performers.size(), report.duration_s, dir.c_str());
  for (const auto& p : report.performers) {
    std::printf("  %-16s", p.stream.c_str());  // (a valid stream id: plain characters)
    for (const auto& l : p.labels)
      std::printf(" %s %.1f s", stream::printable(l.label).c_str(), l.seconds);
    std::printf("\n");
  }
  return 0;
}

}  // namespace kinespec::tools
