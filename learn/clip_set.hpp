#pragma once
/// \file clip_set.hpp
/// A folder of labelled clips, DIR/<category>/<clip>.<bvh|amc> (the layout of ../shared/cmu),
/// optionally with its alternates DIR/alt/<source>/<category>/<clip>, and frame rates from the
/// manifests beside them (DIR/MANIFEST.tsv, DIR/ALT_MANIFEST.tsv; their frame_rate_hz column:
/// the cgspeed salsa BVH headers say 120 Hz, the manifest the true 60 Hz; AMC has no rate).

#include <optional>
#include <string>
#include <vector>

namespace kinespec::learn {

struct LabelledClip {
  std::string category;
  std::string path;
  std::string name;     ///< "<category>/<file>", alternates "alt/<source>/<category>/<file>"
  std::string take;     ///< the file name without extension, e.g. "35_01"
  std::string subject;  ///< the take's prefix before '_', e.g. "35"
  std::optional<double> rate_hz;  ///< from the manifest, if it lists the clip
};

/// Every clip, sorted by name (primary clips first, then alternates when asked for). Throws
/// std::runtime_error if DIR has no category folder with a clip.
[[nodiscard]] std::vector<LabelledClip> list_clips(const std::string& dir,
                                                   bool with_alternates = false);

/// The frame rate a manifest beside a clip gives for it: DIR/MANIFEST.tsv for
/// DIR/<category>/<clip>, DIR/ALT_MANIFEST.tsv for DIR/alt/<source>/<category>/<clip> (the row
/// whose format names the source). std::nullopt if there is no such manifest or row.
[[nodiscard]] std::optional<double> manifest_rate_hz(const std::string& clip_path);

}  // namespace kinespec::learn
