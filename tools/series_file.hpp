#pragma once
#include <string>
#include <vector>

namespace kinespec::tools {

/// Reads one number per line. Blank lines and lines starting with '#' are skipped. Throws
/// std::runtime_error "FILE:LINE: ..." on a token that is not a finite number, or if the file
/// cannot be opened.
std::vector<double> read_series_file(const std::string& path);

/// Writes one number per line with full precision. Throws std::runtime_error on failure.
void write_series_file(const std::string& path, const std::vector<double>& v);

}  // namespace kinespec::tools
