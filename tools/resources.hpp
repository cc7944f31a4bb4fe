#pragma once
/// \file resources.hpp
/// Where the files kinespec ships are: installed (`cmake --install`: PREFIX/share/kinespec/...,
/// found beside the executable, PREFIX/bin/kinespec) or, for a build tree, in the source tree.
#include <string>

namespace kinespec::tools {

/// PREFIX/share/kinespec/`rel` if the running executable is installed there, else
/// KINESPEC_SOURCE_DIR/`source_rel`.
[[nodiscard]] std::string resource_path(const std::string& rel, const std::string& source_rel);

/// The shipped default model and the dashboard's page.
[[nodiscard]] inline std::string default_model_path() {
  return resource_path("models/cmu_default.json", "models/cmu_default.json");
}
[[nodiscard]] inline std::string dashboard_dir() { return resource_path("dashboard", "dashboard"); }
[[nodiscard]] inline std::string study_plot_script() {
  return resource_path("study_plots.py", "tools/study_plots.py");
}

}  // namespace kinespec::tools
