// libFuzzer target: the BVH reader on arbitrary text. A ParseError is the expected answer to
// bad input; anything else (a crash, a sanitizer report, another exception, memory beyond
// libFuzzer's -rss_limit_mb) is a finding, and so is a clip without frames or joints.
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "mocap/readers.hpp"

namespace km = kinespec::mocap;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  try {
    const km::Clip c = km::parse_bvh(text, "fuzz.bvh");
    if (c.frames == 0 || c.skeleton.joints.empty()) {
      std::fprintf(stderr, "parsed a clip without frames or joints\n");
      std::abort();
    }
  } catch (const km::ParseError&) {
  }
  return 0;
}
