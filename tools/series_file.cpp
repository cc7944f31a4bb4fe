#include "series_file.hpp"

#include <charconv>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <stdexcept>

namespace kinespec::tools {

std::vector<double> read_series_file(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path + ": cannot open");
  std::vector<double> v;
  std::string line;
  std::size_t lineno = 0;
  while (std::getline(in, line)) {
    ++lineno;
    const auto b = line.find_first_not_of(" \t\r");
    if (b == std::string::npos || line[b] == '#') continue;
    const auto e = line.find_last_not_of(" \t\r");
    const std::string tok = line.substr(b, e - b + 1);
    double x = 0;
    auto [p, ec] = std::from_chars(tok.data(), tok.data() + tok.size(), x);
    if (ec != std::errc() || p != tok.data() + tok.size()) {
      throw std::runtime_error(path + ":" + std::to_string(lineno) + ": '" + tok +
                               "' is not a number (expected one value per line)");
    }
    if (!std::isfinite(x)) {
      throw std::runtime_error(path + ":" + std::to_string(lineno) + ": '" + tok +
                               "' is not finite");
    }
    v.push_back(x);
  }
  return v;
}

void write_series_file(const std::string& path, const std::vector<double>& v) {
  std::FILE* f = std::fopen(path.c_str(), "w");
  if (!f) throw std::runtime_error(path + ": cannot open for writing");
  for (double x : v) std::fprintf(f, "%.17g\n", x);
  if (std::fclose(f) != 0) throw std::runtime_error(path + ": write failed");
}

}  // namespace kinespec::tools
