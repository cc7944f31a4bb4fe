#include "clip_set.hpp"

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <stdexcept>

namespace kinespec::tools {

namespace fs = std::filesystem;

std::vector<LabelledClip> list_clips(const std::string& dir) {
  if (!fs::is_directory(dir)) throw std::runtime_error(dir + ": not a folder");
  std::map<std::pair<std::string, std::string>, double> rates;  // (category, clip stem) -> Hz
  const fs::path manifest = fs::path(dir) / "MANIFEST.tsv";
  if (fs::exists(manifest)) {
    std::ifstream in(manifest);
    std::string line;
    std::getline(in, line);  // header
    std::vector<std::string> head;
    {
      std::istringstream h(line);
      std::string c;
      while (std::getline(h, c, '\t')) head.push_back(c);
    }
    const auto col = [&](const std::string& name) {
      return std::size_t(std::find(head.begin(), head.end(), name) - head.begin());
    };
    const std::size_t ccat = col("category"), cclip = col("clip"), crate = col("frame_rate_hz");
    while (std::getline(in, line)) {
      std::vector<std::string> f;
      std::istringstream ls(line);
      std::string c;
      while (std::getline(ls, c, '\t')) f.push_back(c);
      if (f.size() > std::max({ccat, cclip, crate}) && !f[crate].empty()) {
        try {
          rates[{f[ccat], f[cclip]}] = std::stod(f[crate]);
        } catch (...) {
        }
      }
    }
  }
  std::vector<LabelledClip> out;
  for (const auto& cat : fs::directory_iterator(dir)) {
    if (!cat.is_directory()) continue;
    const std::string category = cat.path().filename().string();
    if (category == "alt" || category.starts_with("."))
      continue;  // ../shared/cmu keeps alternates in alt/
    for (const auto& f : fs::directory_iterator(cat.path())) {
      const std::string ext = f.path().extension().string();
      if (ext != ".bvh" && ext != ".amc") continue;
      LabelledClip c{category, f.path().string(), category + "/" + f.path().filename().string(),
                     std::nullopt};
      if (auto it = rates.find({category, f.path().stem().string()}); it != rates.end())
        c.rate_hz = it->second;
      out.push_back(c);
    }
  }
  std::sort(out.begin(), out.end(), [](const auto& a, const auto& b) { return a.name < b.name; });
  if (out.empty()) throw std::runtime_error(dir + ": no clips in DIR/<category>/*.bvh|amc");
  return out;
}

}  // namespace kinespec::tools
