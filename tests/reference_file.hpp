#pragma once
// Reads the reference files written by tests/reference/gen_dsp_reference.py: one record per
// line, `tag value value ...`; '#' lines are comments.
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

namespace kinespec::test {

struct RefLine {
  std::string tag;
  std::vector<std::string> words;
  [[nodiscard]] double num(std::size_t i) const { return std::stod(words.at(i)); }
  [[nodiscard]] std::vector<double> nums() const {
    std::vector<double> v;
    v.reserve(words.size());
    for (const auto& w : words) v.push_back(std::stod(w));
    return v;
  }
};

inline std::string reference_dir() { return KINESPEC_TEST_REFERENCE_DIR; }

inline std::vector<RefLine> read_reference(const std::string& name) {
  const std::string path = reference_dir() + "/" + name;
  std::ifstream in(path);
  if (!in) throw std::runtime_error("cannot open reference file " + path);
  std::vector<RefLine> lines;
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream is(line);
    RefLine r;
    is >> r.tag;
    std::string w;
    while (is >> w) r.words.push_back(w);
    lines.push_back(std::move(r));
  }
  return lines;
}

}  // namespace kinespec::test
