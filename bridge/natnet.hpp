#pragma once
/// \file natnet.hpp
/// The parts of OptiTrack's NatNet protocol (version 3.x, Motive 2.x) a
/// skeleton bridge needs. Every message is u16 message id | u16 payload bytes | payload,
/// little-endian, one per UDP datagram. Commands go to the server's command port (1510): a
/// client sends NAT_CONNECT and the server answers NAT_SERVERINFO (its name, version and NatNet
/// version); NAT_REQUEST_MODELDEF is answered by NAT_MODELDEF, the data descriptions, of which
/// the skeletons (dataset type 2: name, id, bones) are read. Every bone is a rigid-body
/// description (name, id, parent id, offset, and in 3.x an int32 marker count with the markers'
/// positions and required labels: 0 markers in what Motive 2.x sends); Motive names the bones
/// with the skeleton's name as a prefix (`Skeleton 002_Hip`), which is taken off.
/// Frames (NAT_FRAMEOFDATA) come on the data port (1511, multicast 239.255.42.99 or unicast):
/// frame number, marker sets, legacy markers and rigid bodies are skipped by their counts, then
/// per skeleton its id and per bone its id, position (x, y, z, metres, Y up) and orientation
/// (qx, qy, qz, qw), mean error and tracking flags; what follows the skeletons is not read.
/// Bone positions must be global (Motive: Streaming > Skeleton Coordinates: Global). No I/O:
/// bytes in, values out, every count checked against the bytes there.

#include <array>
#include <cmath>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "parsed.hpp"
#include "skeleton_stream.hpp"

namespace kinespec::bridge::natnet {

inline constexpr std::uint16_t kCommandPort = 1510;
inline constexpr std::uint16_t kDataPort = 1511;
inline constexpr const char* kMulticastGroup = "239.255.42.99";

enum class Message : std::uint16_t {
  connect = 0,
  server_info = 1,
  request = 2,
  response = 3,
  request_model_def = 4,
  model_def = 5,
  request_frame = 6,
  frame_of_data = 7,
  message_string = 8,
  disconnect = 9,
  keep_alive = 10,
  unrecognized_request = 100,
};

struct Version {
  std::uint8_t major = 0, minor = 0;
  [[nodiscard]] bool at_least(int ma, int mi) const noexcept {
    return major > ma || (major == ma && minor >= mi);
  }
};

/// The versions this bridge reads: NatNet 3.x (Motive 2.x). Frames and descriptions changed
/// layout before 3.0 and in 4.x (Motive 3), which this bridge does not read yet.
[[nodiscard]] inline bool supported(Version v) noexcept {
  return v.at_least(3, 0) && !v.at_least(4, 0);
}

/// A message as a datagram: id, payload size, payload.
[[nodiscard]] std::string encode(Message id, std::string_view payload);
/// NAT_CONNECT as NatNet 3 clients send it: the client's name and its NatNet version 3.1.
[[nodiscard]] std::string encode_connect();

/// A datagram's id and payload; std::nullopt with `why` if it is shorter than its header or
/// its size field disagrees with its length.
struct Datagram {
  Message id;
  std::string_view payload;
};
[[nodiscard]] std::optional<Datagram> split(std::string_view datagram, std::string& why);

struct ServerInfo {
  std::string name;
  std::array<std::uint8_t, 4> app_version{}, natnet_version{};
  std::uint64_t clock_hz = 0;   ///< its high-resolution clock (3.0+), 0 if not sent
  std::uint16_t data_port = 0;  ///< the port it sends frames from (3.0+), 0 if not sent
  [[nodiscard]] Version version() const noexcept { return {natnet_version[0], natnet_version[1]}; }
};
/// NAT_SERVERINFO's payload: name (256 bytes, NUL-padded), app version, NatNet version, and in
/// 3.0+ a clock frequency, the data port and multicast settings (not read).
[[nodiscard]] std::optional<ServerInfo> parse_server_info(std::string_view payload,
                                                          std::string& why);

struct SkeletonDef {
  std::string name;
  std::int32_t id = 0;
  std::vector<SegmentDef> bones;  ///< parent id 0: the root (NatNet's convention)
};
/// The skeletons of NAT_MODELDEF's payload (other dataset types skipped), bone names without
/// their skeleton's prefix. Throws std::runtime_error naming the dataset and byte offset on what
/// it cannot read. `bytes_read`, where given: where the last dataset ended (the payload's size
/// when the layout was read right).
[[nodiscard]] std::vector<SkeletonDef> parse_model_def(std::string_view payload, Version v,
                                                       std::size_t* bytes_read = nullptr);
/// A bone's name without Motive's prefix: `Skeleton 002_Hip` of skeleton `Skeleton 002` is
/// `Hip`; a name without the prefix stays as it is.
[[nodiscard]] std::string bone_name(std::string_view skeleton, std::string bone);

struct Skeleton {
  std::int32_t id = 0;
  std::vector<SegmentSample> bones;  ///< bone ids as the definitions give them
};
struct Frame {
  std::uint32_t frame_number = 0;
  std::vector<Skeleton> skeletons;
  /// The server's timestamp (s), read past labeled markers, force plates, devices and timecode;
  /// NaN where those do not parse (the skeletons still count).
  double timestamp_s = NAN;
  /// 3.0+: camera mid-exposure and transmit time on the server's high-resolution clock (0 if
  /// absent): their difference over ServerInfo::clock_hz is the system's own latency.
  std::uint64_t mid_exposure = 0, transmit = 0;
  /// Where the frame ended (after its params and end-of-data tag: the payload's size when the
  /// whole layout was read), 0 where it was not read to its end.
  std::size_t bytes_read = 0;
};
/// NAT_FRAMEOFDATA's payload into `out` (vectors reused): the skeletons, and the timestamp.
/// Bone ids sent as (skeleton id << 16 | bone id) are reduced to the bone id. False, saying what
/// is wrong, when the frame does not parse up to its skeletons (what follows them may be cut).
Parsed parse_frame(std::string_view payload, Version v, Frame& out);

}  // namespace kinespec::bridge::natnet
