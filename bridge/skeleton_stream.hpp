#pragma once
/// \file skeleton_stream.hpp
/// A capture system's skeleton as a kinespec stream, whatever the system: its segments (id,
/// name, parent) become the description's joints, ordered so that parents come first; each
/// frame's segment positions (by id) become world joint positions in metres with Y up, and the
/// root segment's orientation the frame's root orientation. The bridges (qtm, natnet) parse
/// their protocol into SegmentSample and hand it here.

#include <array>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <unordered_map>
#include <vector>

#include "parsed.hpp"
#include "stream/wire.hpp"

namespace kinespec::bridge {

struct SegmentDef {
  std::uint32_t id = 0;
  std::string name;
  std::optional<std::uint32_t> parent_id;  ///< none for the root
};

struct SegmentSample {
  std::uint32_t id = 0;
  float position[3]{};  ///< the system's units and axes
  float rotation[4]{};  ///< quaternion x, y, z, w in the system's axes
};

/// From a system's coordinates to kinespec's (metres, Y up, right-handed).
struct AxisConversion {
  double metres_per_unit = 0.001;  ///< QTM: millimetres
  bool z_up = true;                ///< QTM's default; NatNet streams Y up
  /// Z up -> Y up is the rotation of -90 degrees about X: (x, y, z) -> (x, z, -y).
  void position(const float in[3], float out[3]) const noexcept;
  /// An orientation (x, y, z, w in) expressed in the new axes, as w, x, y, z (kinespec's): the
  /// rotation's axis converted like a position, its angle kept (c q c*).
  [[nodiscard]] std::array<float, 4> orientation(const float xyzw[4]) const noexcept;
};

class SkeletonStream {
 public:
  /// Throws std::invalid_argument for no segments, more than wire's kMaxJoints, more than one
  /// root, a parent that is not a segment, or a cycle.
  SkeletonStream(std::string stream_id, std::uint32_t session, double rate_hz, std::string source,
                 const std::vector<SegmentDef>& segments, AxisConversion axes);

  /// The description; body_height is 0 until set_body_height() or the first frame().
  [[nodiscard]] const stream::StreamInfo& info() const noexcept { return info_; }
  /// The standing height in metres (`--body-height`); otherwise frame() estimates it from the
  /// first frame: the extent of the joints along the up axis plus the length of the head
  /// segment's bone to its parent (the head segment starts at the top of the neck, below the
  /// crown).
  void set_body_height(double metres) { info_.body_height = metres; }
  [[nodiscard]] bool has_body_height() const noexcept { return info_.body_height > 0; }
  /// A new session of the same skeleton (the system restarted its measurement).
  void set_session(std::uint32_t session) noexcept { info_.session = session; }
  /// Segments given relative to their parent (QTM's `Skeleton` component without `:global`):
  /// each segment's position and orientation in its parent's frame, the root's in the world's.
  /// frame() then composes world positions, parents first: R = R_parent r, p = p_parent +
  /// R_parent x (in double, in the system's units, before the axis conversion).
  void set_local(bool local) noexcept { local_ = local; }
  [[nodiscard]] bool local() const noexcept { return local_; }

  /// Converts one frame's segments (any order; each id once) into `out`. False, saying what is
  /// wrong, for a segment missing or unknown or a non-finite value.
  Parsed frame(std::span<const SegmentSample> segments, std::uint64_t sequence,
               std::uint64_t capture_time_ns, stream::FrameData& out);

 private:
  void compose(stream::FrameData& out);  // local_: world positions from the parents' transforms

  stream::StreamInfo info_;
  AxisConversion axes_;
  std::unordered_map<std::uint32_t, std::size_t> joint_of_id_;  // segment id -> joint index
  std::size_t head_ = SIZE_MAX;                                 // the joint named like a head
  std::vector<char> seen_;
  bool local_ = false;
  std::vector<std::array<double, 7>> world_;  // local_: per joint x, y, z, qx, qy, qz, qw
};

}  // namespace kinespec::bridge
