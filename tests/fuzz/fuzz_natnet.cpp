// libFuzzer target: NatNet 3.1 datagrams as a server sends them (the input is a sequence of
// datagrams, each prefixed by its u16 length): split, the data descriptions, frames and their
// conversion to kinespec frames (bridge/). Invariants: a frame that parses has bones that fit its
// bytes; a converted frame has three finite coordinates per joint.
#include <cmath>
#include <cstdint>
#include <cstring>
#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

#include "bridge/natnet.hpp"
#include "bridge/skeleton_stream.hpp"
#include "check.hpp"
#include "stream/log.hpp"

namespace kb = kinespec::bridge;
namespace nn = kinespec::bridge::natnet;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const bool quiet = [] {
    kinespec::stream::log_level() = kinespec::stream::LogLevel::error;
    return true;
  }();
  (void)quiet;
  const nn::Version v{3, 1};
  std::vector<kb::SkeletonStream> streams;
  std::unordered_map<std::int32_t, std::size_t> by_id;
  nn::Frame frame;
  kinespec::stream::FrameData out;
  std::string why;
  std::size_t at = 0;
  while (size - at >= 2) {
    std::uint16_t n;
    std::memcpy(&n, data + at, 2);
    at += 2;
    const std::size_t len = std::min<std::size_t>(n, size - at);
    const std::string_view d(reinterpret_cast<const char*>(data) + at, len);
    at += len;
    const auto m = nn::split(d, why);
    if (!m) continue;
    if (m->id == nn::Message::model_def) {
      streams.clear();
      by_id.clear();
      try {
        for (const auto& s : nn::parse_model_def(m->payload, v)) {
          by_id[s.id] = streams.size();
          streams.emplace_back("s" + std::to_string(streams.size()), 1, 120.0, "fuzz", s.bones,
                               kb::AxisConversion{1.0, false});
        }
      } catch (const std::exception&) {
        streams.clear();
        by_id.clear();
      }
    } else if (m->id == nn::Message::frame_of_data) {
      if (!nn::parse_frame(m->payload, v, frame)) continue;
      std::size_t bones = 0;
      for (const auto& s : frame.skeletons) bones += s.bones.size();
      check(4 + 16 + 38 * bones <= m->payload.size(), "parsed bones fit the frame");
      for (const auto& s : frame.skeletons) {
        const auto it = by_id.find(s.id);
        if (it == by_id.end()) continue;
        auto& st = streams[it->second];
        if (!st.frame(s.bones, frame.frame_number, 0, out)) continue;
        check(out.positions.size() == 3 * st.info().joint_names.size(), "three per joint");
        for (float x : out.positions) check(std::isfinite(x), "finite positions");
      }
    }
  }
  return 0;
}
