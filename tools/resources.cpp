#include "resources.hpp"

#include <filesystem>

namespace kinespec::tools {

std::string resource_path(const std::string& rel, const std::string& source_rel) {
  namespace fs = std::filesystem;
  std::error_code ec;
  const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  if (!ec) {
    const fs::path installed = exe.parent_path().parent_path() / "share" / "kinespec" / rel;
    if (fs::exists(installed, ec)) return installed.string();
  }
  return (fs::path(KINESPEC_SOURCE_DIR) / source_rel).string();
}

}  // namespace kinespec::tools
