#include "clip_set.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <stdexcept>
#include <tuple>

#include "learn/model.hpp"
#include "stream/text.hpp"

namespace kinespec::learn {

namespace fs = std::filesystem;

namespace {

struct ManifestRow {
  std::string category, clip, format;
  double rate_hz;
};

std::vector<std::string> split_tabs(const std::string& line) {
  std::vector<std::string> f;
  std::istringstream ls(line);
  std::string c;
  while (std::getline(ls, c, '\t')) f.push_back(c);
  return f;
}

/// The rows of a manifest that give a rate (none if the file does not exist).
std::vector<ManifestRow> read_manifest(const fs::path& file) {
  std::vector<ManifestRow> rows;
  std::ifstream in(file);
  if (!in) return rows;
  std::string line;
  std::getline(in, line);
  const auto head = split_tabs(line);
  const auto col = [&](const std::string& name) {
    return std::size_t(std::find(head.begin(), head.end(), name) - head.begin());
  };
  const std::size_t ccat = col("category"), cclip = col("clip"), cfmt = col("format"),
                    crate = col("frame_rate_hz");
  if (std::max({ccat, cclip, crate}) >= head.size()) return rows;
  while (std::getline(in, line)) {
    const auto f = split_tabs(line);
    if (f.size() <= std::max({ccat, cclip, crate}) || f[crate].empty()) continue;
    try {
      rows.push_back({f[ccat], f[cclip], cfmt < f.size() ? f[cfmt] : "", std::stod(f[crate])});
    } catch (const std::exception&) {
    }
  }
  return rows;
}

std::optional<double> find_rate(const std::vector<ManifestRow>& rows, const std::string& category,
                                const std::string& clip, const std::string& source) {
  for (const auto& r : rows)
    if (r.category == category && r.clip == clip &&
        (source.empty() || r.format.find(source) != std::string::npos))
      return r.rate_hz;
  return std::nullopt;
}

void add_folder(const fs::path& folder, const std::string& category, const std::string& prefix,
                const std::vector<ManifestRow>& manifest, const std::string& source,
                std::vector<LabelledClip>& out) {
  // (not label_problem: a folder `still` holds clips whose expected label is still)
  if (const auto why = stream::name_problem(category, "the folder's name, its category,",
                                            kMaxLabelBytes);
      !why.empty())
    throw std::runtime_error(stream::printable(folder.string()) + ": " + why);
  for (const auto& f : fs::directory_iterator(folder)) {
    const std::string ext = f.path().extension().string();
    if (ext != ".bvh" && ext != ".amc") continue;
    LabelledClip c;
    c.category = category;
    c.path = f.path().string();
    c.name = prefix + category + "/" + f.path().filename().string();
    c.take = f.path().stem().string();
    c.subject = c.take.substr(0, c.take.find('_'));
    c.rate_hz = find_rate(manifest, category, c.take, source);
    out.push_back(c);
  }
}

}  // namespace

std::vector<LabelledClip> list_clips(const std::string& dir, bool with_alternates) {
  if (!fs::is_directory(dir)) throw std::runtime_error(dir + ": not a folder");
  const auto primary = read_manifest(fs::path(dir) / "MANIFEST.tsv");
  std::vector<LabelledClip> out;
  for (const auto& cat : fs::directory_iterator(dir)) {
    if (!cat.is_directory()) continue;
    const std::string category = cat.path().filename().string();
    if (category == "alt" || category.starts_with(".")) continue;
    add_folder(cat.path(), category, "", primary, "", out);
  }
  auto by_name = [](const auto& a, const auto& b) { return a.name < b.name; };
  std::sort(out.begin(), out.end(), by_name);
  if (with_alternates && fs::is_directory(fs::path(dir) / "alt")) {
    const auto alt = read_manifest(fs::path(dir) / "ALT_MANIFEST.tsv");
    std::vector<LabelledClip> more;
    for (const auto& src : fs::directory_iterator(fs::path(dir) / "alt")) {
      if (!src.is_directory()) continue;
      const std::string source = src.path().filename().string();
      for (const auto& cat : fs::directory_iterator(src.path()))
        if (cat.is_directory())
          add_folder(cat.path(), cat.path().filename().string(), "alt/" + source + "/", alt, source,
                     more);
    }
    std::sort(more.begin(), more.end(), by_name);
    out.insert(out.end(), more.begin(), more.end());
  }
  if (out.empty()) throw std::runtime_error(dir + ": no clips in DIR/<category>/*.bvh|amc");
  return out;
}

std::optional<double> manifest_rate_hz(const std::string& clip_path) {
  std::error_code ec;
  const fs::path p = fs::weakly_canonical(fs::path(clip_path), ec);
  if (ec) return std::nullopt;
  const std::string take = p.stem().string();
  const fs::path cat_dir = p.parent_path();
  const std::string category = cat_dir.filename().string();
  const fs::path dir = cat_dir.parent_path();
  if (auto r = find_rate(read_manifest(dir / "MANIFEST.tsv"), category, take, "")) return r;
  // DIR/alt/<source>/<category>/<clip>
  const fs::path alt = dir.parent_path();
  if (alt.filename() == "alt")
    return find_rate(read_manifest(alt.parent_path() / "ALT_MANIFEST.tsv"), category, take,
                     dir.filename().string());
  return std::nullopt;
}

}  // namespace kinespec::learn
