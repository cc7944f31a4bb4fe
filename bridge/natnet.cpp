#include "natnet.hpp"

#include <cmath>
#include <cstring>
#include <stdexcept>

namespace kinespec::bridge::natnet {

namespace {

/// A bounded cursor over a payload: every read checks the bytes left.
class Cursor {
 public:
  explicit Cursor(std::string_view b) : b_(b) {}
  [[nodiscard]] std::size_t offset() const noexcept { return at_; }
  [[nodiscard]] std::size_t left() const noexcept { return b_.size() - at_; }
  bool skip(std::size_t n) {
    if (n > left()) return false;
    at_ += n;
    return true;
  }
  template <class T>
  bool read(T& v) {
    if (sizeof v > left()) return false;
    std::memcpy(&v, b_.data() + at_, sizeof v);
    at_ += sizeof v;
    return true;
  }
  /// A NUL-terminated string.
  bool read(std::string& s) {
    const auto e = b_.find('\0', at_);
    if (e == std::string_view::npos) return false;
    s.assign(b_.substr(at_, e - at_));
    at_ = e + 1;
    return true;
  }
  bool skip_string() {
    std::string s;
    return read(s);
  }
  /// A count of items of `item_bytes` each that the bytes left can hold.
  bool count(std::int32_t& n, std::size_t item_bytes) {
    return read(n) && n >= 0 && std::size_t(n) <= left() / std::max<std::size_t>(item_bytes, 1);
  }

 private:
  std::string_view b_;
  std::size_t at_ = 0;
};

/// A rigid body description's markers (3.0+): a count, then per marker its position (3 floats)
/// and its required active label (int32). (4.0 adds their names; 4.x is not read.)
bool skip_markers(Cursor& c) {
  std::int32_t n = 0;
  return c.count(n, 16) && c.skip(std::size_t(n) * 16);
}

void put_u16(std::string& out, std::uint16_t v) {
  char b[2];
  std::memcpy(b, &v, 2);
  out.append(b, 2);
}

}  // namespace

std::string encode(Message id, std::string_view payload) {
  std::string out;
  put_u16(out, std::uint16_t(id));
  put_u16(out, std::uint16_t(payload.size()));
  out.append(payload);
  return out;
}

std::string encode_connect() {
  // sSender of NatNet 3 clients: name[256], application version[4], NatNet version[4]
  std::string p(256, '\0');
  std::memcpy(p.data(), "kinespec", 8);
  p += std::string("\x00\x02\x00\x00", 4);  // kinespec 0.2
  p += std::string("\x03\x01\x00\x00", 4);  // NatNet 3.1
  return encode(Message::connect, p);
}

std::optional<Datagram> split(std::string_view d, std::string& why) {
  if (d.size() < 4) {
    why = "a datagram of " + std::to_string(d.size()) + " bytes, shorter than its header";
    return std::nullopt;
  }
  std::uint16_t id, n;
  std::memcpy(&id, d.data(), 2);
  std::memcpy(&n, d.data() + 2, 2);
  if (n != d.size() - 4) {
    why = "a datagram of " + std::to_string(d.size()) + " bytes says its payload is " +
          std::to_string(n) + " bytes";
    return std::nullopt;
  }
  return Datagram{Message(id), d.substr(4)};
}

std::optional<ServerInfo> parse_server_info(std::string_view p, std::string& why) {
  if (p.size() < 264) {
    why = "server info of " + std::to_string(p.size()) + " bytes (at least 264)";
    return std::nullopt;
  }
  ServerInfo s;
  s.name.assign(p.data(), strnlen(p.data(), 256));
  std::memcpy(s.app_version.data(), p.data() + 256, 4);
  std::memcpy(s.natnet_version.data(), p.data() + 260, 4);
  if (p.size() >= 272) std::memcpy(&s.clock_hz, p.data() + 264, 8);
  if (p.size() >= 274) std::memcpy(&s.data_port, p.data() + 272, 2);
  return s;
}

std::string bone_name(std::string_view skeleton, std::string bone) {
  if (bone.size() > skeleton.size() + 1 && bone.compare(0, skeleton.size(), skeleton) == 0 &&
      bone[skeleton.size()] == '_')
    bone.erase(0, skeleton.size() + 1);
  return bone;
}

std::vector<SkeletonDef> parse_model_def(std::string_view payload, Version v,
                                         std::size_t* bytes_read) {
  if (!supported(v))
    throw std::runtime_error("NatNet " + std::to_string(v.major) + "." + std::to_string(v.minor) +
                             " descriptions are not read (3.x is)");
  Cursor c(payload);
  std::vector<SkeletonDef> out;
  std::int32_t datasets = 0;
  auto fail = [&](const std::string& what) {
    throw std::runtime_error("NatNet data descriptions, byte " + std::to_string(c.offset()) + ": " +
                             what);
  };
  if (!c.count(datasets, 4)) fail("no dataset count");
  for (std::int32_t d = 0; d < datasets; ++d) {
    std::int32_t type = -1, n = 0;
    if (!c.read(type)) fail("dataset " + std::to_string(d) + " has no type");
    const std::string where =
        "dataset " + std::to_string(d) + " (type " + std::to_string(type) + ")";
    bool ok = true;
    switch (type) {
      case 0:  // marker set: name, marker names
        ok = c.skip_string() && c.count(n, 1);
        for (std::int32_t k = 0; ok && k < n; ++k) ok = c.skip_string();
        break;
      case 1:  // rigid body: name, id, parent, offset, its markers
        ok = c.skip_string() && c.skip(20) && skip_markers(c);
        break;
      case 2: {  // skeleton: name, id, bones (each a rigid body description)
        SkeletonDef s;
        ok = c.read(s.name) && c.read(s.id) && c.count(n, 25);
        for (std::int32_t k = 0; ok && k < n; ++k) {
          SegmentDef b;
          std::int32_t id = 0, parent = 0;
          ok = c.read(b.name) && c.read(id) && c.read(parent) && c.skip(12) && skip_markers(c);
          if (!ok) break;
          if (id < 0 || parent < 0) fail(where + ": bone " + b.name + " has a negative id");
          b.name = bone_name(s.name, std::move(b.name));
          b.id = std::uint32_t(id);
          if (parent != 0) b.parent_id = std::uint32_t(parent);  // 0: the root
          s.bones.push_back(std::move(b));
        }
        if (ok) out.push_back(std::move(s));
        break;
      }
      case 3: {  // force plate: id, serial, size, origin, calibration, corners, types, channels
        ok = c.skip(4) && c.skip_string() && c.skip(4 * (2 + 3 + 144 + 12) + 8) && c.count(n, 1);
        for (std::int32_t k = 0; ok && k < n; ++k) ok = c.skip_string();
        break;
      }
      case 4: {  // device: id, name, serial, types, channels
        ok = c.skip(4) && c.skip_string() && c.skip_string() && c.skip(8) && c.count(n, 1);
        for (std::int32_t k = 0; ok && k < n; ++k) ok = c.skip_string();
        break;
      }
      case 5:  // camera: name, position, orientation
        ok = c.skip_string() && c.skip(28);
        break;
      default:
        fail(where + " is unknown (a 3.x description cannot be skipped without its layout)");
    }
    if (!ok) fail(where + " runs past the end of the descriptions");
  }
  if (bytes_read) *bytes_read = c.offset();
  return out;
}

Parsed parse_frame(std::string_view payload, Version v, Frame& out) {
  if (!supported(v))
    return Parsed::failure("NatNet " + std::to_string(v.major) + "." + std::to_string(v.minor) +
                           " frames are not read (3.x is)");
  Cursor c(payload);
  std::int32_t n = 0;
  if (!c.read(out.frame_number)) return Parsed::failure("a frame without its frame number");
  if (!c.count(n, 5)) return Parsed::failure("a marker set count the frame cannot hold");
  for (std::int32_t k = 0; k < n; ++k) {
    std::int32_t markers = 0;
    if (!c.skip_string() || !c.count(markers, 12) || !c.skip(std::size_t(markers) * 12))
      return Parsed::failure("marker set " + std::to_string(k) + " runs past the frame");
  }
  if (!c.count(n, 12) || !c.skip(std::size_t(n) * 12))
    return Parsed::failure("legacy markers run past the frame");
  constexpr std::size_t kBody = 4 + 28 + 4 + 2;  // id, position + orientation, error, params
  if (!c.count(n, kBody) || !c.skip(std::size_t(n) * kBody))
    return Parsed::failure("rigid bodies run past the frame");
  std::int32_t skeletons = 0;
  if (!c.count(skeletons, 8)) return Parsed::failure("a skeleton count the frame cannot hold");
  out.skeletons.resize(std::size_t(skeletons));
  for (auto& s : out.skeletons) {
    std::int32_t bones = 0;
    if (!c.read(s.id) || !c.count(bones, kBody))
      return Parsed::failure("a skeleton's bone count the frame cannot hold");
    s.bones.resize(std::size_t(bones));
    for (auto& b : s.bones) {
      std::int32_t id = 0;
      float error = 0;
      std::int16_t params = 0;
      c.read(id);
      for (float& x : b.position) c.read(x);
      for (float& x : b.rotation) c.read(x);
      c.read(error);
      c.read(params);
      if (std::uint32_t(id) >> 16 == std::uint32_t(s.id)) id &= 0xFFFF;  // (skeleton << 16 | bone)
      b.id = std::uint32_t(id);
    }
  }
  // After the skeletons: labeled markers (id, position, size, params, residual), force plates
  // and devices (id, channels of frames of floats), timecode, then the timestamp.
  out.timestamp_s = NAN;
  out.mid_exposure = out.transmit = 0;
  out.bytes_read = 0;
  constexpr std::size_t kLabeled = 4 + 12 + 4 + 2 + 4;
  if (!c.count(n, kLabeled) || !c.skip(std::size_t(n) * kLabeled)) return {};
  for (int group = 0; group < 2; ++group) {  // force plates, then devices
    if (!c.count(n, 8)) return {};
    for (std::int32_t k = 0; k < n; ++k) {
      std::int32_t channels = 0;
      if (!c.skip(4) || !c.count(channels, 4)) return {};
      for (std::int32_t ch = 0; ch < channels; ++ch) {
        std::int32_t samples = 0;
        if (!c.count(samples, 4) || !c.skip(std::size_t(samples) * 4)) return {};
      }
    }
  }
  double t = NAN;
  if (c.skip(8) && c.read(t) && std::isfinite(t)) out.timestamp_s = t;
  std::uint64_t received = 0;
  if (!(c.read(out.mid_exposure) && c.read(received) && c.read(out.transmit))) {
    out.mid_exposure = out.transmit = 0;
    return {};
  }
  std::int16_t params = 0;
  std::int32_t end_of_data = 0;
  if (c.read(params) && c.read(end_of_data)) out.bytes_read = c.offset();
  return {};
}

}  // namespace kinespec::bridge::natnet
