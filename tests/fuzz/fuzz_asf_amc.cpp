// libFuzzer target: the ASF/AMC reader. Input: the ASF text, a line "%%AMC%%", the AMC text
// (without the line, all of it is the ASF and the AMC is a two-frame motion of the root). A
// ParseError is the expected answer to bad input; anything else is a finding.
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "mocap/readers.hpp"

namespace km = kinespec::mocap;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string all(reinterpret_cast<const char*>(data), size);
  const std::string sep = "\n%%AMC%%\n";
  std::string asf = all,
              amc = ":FULLY-SPECIFIED\n:DEGREES\n1\nroot 0 0 0 0 0 0\n2\nroot 1 0 0 0 0 0\n";
  if (const auto at = all.find(sep); at != std::string::npos) {
    asf = all.substr(0, at);
    amc = all.substr(at + sep.size());
  }
  try {
    const km::Clip c = km::parse_asf_amc(asf, "fuzz.asf", amc, "fuzz.amc");
    if (c.frames == 0 || c.skeleton.joints.empty()) {
      std::fprintf(stderr, "parsed a clip without frames or joints\n");
      std::abort();
    }
  } catch (const km::ParseError&) {
  }
  return 0;
}
