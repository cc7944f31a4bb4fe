// libFuzzer target: what a QTM RT server sends, as one TCP byte stream cut at arbitrary places
// (the first byte picks the chunk size): PacketReader, the skeleton XML, data packets and their
// conversion to kinespec frames (bridge/). Invariants: no packet beyond kMaxPacketBytes; a data
// packet that parses fits its bytes; a converted frame has three finite coordinates per joint.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <optional>
#include <string_view>
#include <vector>

#include "bridge/qtm.hpp"
#include "bridge/skeleton_stream.hpp"
#include "check.hpp"
#include "stream/log.hpp"

namespace kb = kinespec::bridge;
namespace qtm = kinespec::bridge::qtm;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const bool quiet = [] {
    kinespec::stream::log_level() = kinespec::stream::LogLevel::error;
    return true;
  }();
  (void)quiet;
  if (size < 1) return 0;
  const std::size_t chunk = 1 + data[0] % 64 * 97;
  const std::string_view bytes(reinterpret_cast<const char*>(data) + 1, size - 1);
  qtm::PacketReader reader;
  std::vector<kb::SkeletonStream> streams;
  qtm::DataFrame frame;
  kinespec::stream::FrameData out;
  for (std::size_t at = 0; at < bytes.size() && reader.broken().empty(); at += chunk) {
    reader.append(bytes.substr(at, chunk));
    while (auto p = reader.next()) {
      check(p->payload.size() + qtm::kHeaderBytes <= qtm::kMaxPacketBytes, "packet size bounded");
      if (p->type == qtm::PacketType::xml) {
        try {
          streams.clear();
          for (const auto& def : qtm::parse_skeleton_parameters(p->text()))
            streams.emplace_back(def.name.empty() ? "s" : def.name, 1, 100.0, "fuzz", def.segments,
                                 kb::AxisConversion{});
        } catch (const std::exception&) {
          streams.clear();
        }
      } else if (p->type == qtm::PacketType::data) {
        if (!qtm::parse_data(p->payload, frame)) continue;
        std::size_t segments = 0;
        for (const auto& s : frame.skeletons) segments += s.size();
        check(16 + 12 + 4 * frame.skeletons.size() + 32 * segments <= p->payload.size() ||
                  !frame.has_skeletons,
              "parsed segments fit the packet");
        for (std::size_t i = 0; i < std::min(streams.size(), frame.skeletons.size()); ++i) {
          if (!streams[i].frame(frame.skeletons[i], frame.frame_number, 0, out)) continue;
          check(out.positions.size() == 3 * streams[i].info().joint_names.size(),
                "three coordinates per joint");
          for (float v : out.positions) check(std::isfinite(v), "finite positions");
          check(streams[i].info().body_height > 0, "a body height");
        }
      }
    }
  }
  return 0;
}
