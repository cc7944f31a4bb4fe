#pragma once
/// \file readers.hpp
/// Readers for BVH and CMU Acclaim ASF/AMC files. Every error is a ParseError whose message
/// names the file, the line (and the token) and what was expected.

#include <optional>
#include <stdexcept>
#include <string>

#include "skeleton.hpp"

namespace kinespec::mocap {

struct ParseError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

/// BVH: any channel order per joint, position channels on any joint, End Sites (named
/// `<parent>_end`), CRLF and tabs, `Frame Time:` written as `.0083333`. Throws ParseError.
[[nodiscard]] Clip read_bvh(const std::string& path);
[[nodiscard]] Clip parse_bvh(const std::string& text, const std::string& name);

/// ASF skeleton + AMC motion: `:units` (length, angle deg|rad), `:root` order / axis / position /
/// orientation, bone `direction`, `length`, `axis` with its order, `dof` subsets, `limits`
/// (read, not enforced), `:hierarchy`. Joints are placed at bone starts (a bone's start is its
/// parent's end); each leaf bone gets an end joint `<bone>_end` at its tip. AMC files carry no
/// frame rate: `rate_hz` gives it (CMU: 120 Hz unless the subject was captured otherwise).
/// Throws ParseError.
[[nodiscard]] Clip read_asf_amc(const std::string& asf_path, const std::string& amc_path,
                                double rate_hz = 120.0);
/// The same from texts in memory; the names only name them in errors.
[[nodiscard]] Clip parse_asf_amc(const std::string& asf_text, const std::string& asf_name,
                                 const std::string& amc_text, const std::string& amc_name,
                                 double rate_hz = 120.0);

/// Reads a clip by extension: .bvh, or .amc with the subject's .asf beside it (`<subject>.asf`
/// for `<subject>_<trial>.amc`, else the only .asf in the folder). `rate_hz`, if given, replaces
/// the file's frame rate.
[[nodiscard]] Clip read_clip(const std::string& path, std::optional<double> rate_hz = {});

}  // namespace kinespec::mocap
