#pragma once
/// \file qtm.hpp
/// The parts of Qualisys' QTM real-time (RT) protocol a skeleton bridge needs, little-endian
/// port (base port + 1, 22223 by default): packets of an 8-byte header (u32 size including the
/// header, u32 type) and a payload; commands and their answers as NUL-terminated strings; the
/// skeleton definitions as XML (`GetParameters Skeleton`); frames as data packets of components,
/// of which the skeleton component (type 18) is read: per skeleton a segment count and per
/// segment its id, position (x, y, z) and orientation quaternion (x, y, z, w), float32, in
/// millimetres, Z up by default: in QTM's global frame when streamed as `Skeleton:global`, each
/// segment in its parent's frame when streamed as `Skeleton`. No I/O here: bytes in, values out,
/// and every count checked against the bytes that are there.

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "parsed.hpp"
#include "skeleton_stream.hpp"

namespace kinespec::bridge::qtm {

inline constexpr std::uint16_t kDefaultPort = 22223;  ///< little-endian RT protocol
inline constexpr const char* kProtocolVersion = "1.25";
inline constexpr std::uint32_t kSkeletonComponent = 18;
inline constexpr std::size_t kHeaderBytes = 8;
/// Packets larger than this are refused as absurd (a skeleton frame of 20 performers x 100
/// segments is ~64 KB; the XML of as many definitions a few hundred KB).
inline constexpr std::size_t kMaxPacketBytes = 16u << 20;

enum class PacketType : std::uint32_t {
  error = 0,
  command = 1,
  xml = 2,
  data = 3,
  no_more_data = 4,
  c3d_file = 5,
  event = 6,
  discover = 7,
  qtm_file = 8,
};

struct Packet {
  PacketType type = PacketType::error;
  std::string payload;  ///< without the header
  /// The payload as text up to its first NUL (commands, errors, XML).
  [[nodiscard]] std::string_view text() const;
};

/// A packet as bytes: header (size, type, little-endian) + payload.
[[nodiscard]] std::string encode_packet(PacketType type, std::string_view payload);
/// A command packet: the text and its terminating NUL.
[[nodiscard]] std::string encode_command(std::string_view text);

/// Cuts a TCP byte stream into packets. A size below the header's or above kMaxPacketBytes
/// means the framing is lost: next() returns std::nullopt with `broken()` set (the connection
/// must be closed; nothing after it can be trusted).
class PacketReader {
 public:
  void append(std::string_view bytes);
  /// The next whole packet, or std::nullopt (more bytes needed, or broken()).
  [[nodiscard]] std::optional<Packet> next();
  [[nodiscard]] const std::string& broken() const noexcept { return broken_; }

 private:
  std::string buf_;
  std::size_t pos_ = 0;
  std::string broken_;
};

struct SkeletonDef {
  std::string name;
  std::vector<SegmentDef> segments;  ///< in the order of the XML
};

/// Caps on a skeleton definition, checked while it is read: a QTM skeleton has 20-70 segments
/// (with fingers) and the bridge sends at most 256 skeletons (bridge_loop.hpp).
inline constexpr std::size_t kMaxDefinedSkeletons = 4096;
inline constexpr std::size_t kMaxSegmentsPerSkeleton = 1024;
inline constexpr std::size_t kMaxSegments = 65536;  ///< in all skeletons of one answer

/// The skeletons of a `GetParameters Skeleton` answer: every <Skeleton Name="..."> and its
/// <Segment Name="..." ID="..." [Parent_ID="..."]> elements (nested or flat; other elements and
/// attributes are ignored). Reads one tag at a time: the memory it takes is that of the result.
/// Throws std::runtime_error naming the element and the byte offset on XML it cannot read (an
/// unterminated tag, a missing or non-numeric ID, a duplicate segment ID, a Parent_ID that is
/// no segment of the skeleton) and on more segments than the caps above.
[[nodiscard]] std::vector<SkeletonDef> parse_skeleton_parameters(std::string_view xml);

struct DataFrame {
  std::uint64_t timestamp_us = 0;  ///< from the start of the capture
  std::uint32_t frame_number = 0;
  bool has_skeletons = false;                         ///< the packet had a skeleton component
  std::vector<std::vector<SegmentSample>> skeletons;  ///< in the order of the definitions
};

/// Parses a data packet's payload into `out` (its vectors reused). Components of other types
/// are skipped by their size. False, saying what is wrong, for a payload shorter than its
/// header, a component size that is below its header or runs past the packet, a skeleton or
/// segment count the component's bytes cannot hold.
Parsed parse_data(std::string_view payload, DataFrame& out);

}  // namespace kinespec::bridge::qtm
