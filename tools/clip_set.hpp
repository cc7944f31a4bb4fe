#pragma once
/// \file clip_set.hpp
/// A folder of labelled clips, DIR/<category>/<clip>.<bvh|amc> (the layout of ../shared/cmu),
/// with frame rates from DIR/MANIFEST.tsv where it has them (its frame_rate_hz column; the
/// cgspeed salsa BVH headers say 120 Hz, the manifest the true 60 Hz), else from the files.

#include <optional>
#include <string>
#include <vector>

namespace kinespec::tools {

struct LabelledClip {
  std::string category;
  std::string path;
  std::string name;               ///< "<category>/<file name>"
  std::optional<double> rate_hz;  ///< from the manifest, if it lists the clip
};

/// Every clip, sorted by category then name. Throws std::runtime_error if DIR has no category
/// folder with a clip.
[[nodiscard]] std::vector<LabelledClip> list_clips(const std::string& dir);

}  // namespace kinespec::tools
