#include "qtm.hpp"

#include <charconv>
#include <cstring>
#include <map>
#include <set>
#include <stdexcept>

namespace kinespec::bridge::qtm {

namespace {

std::uint32_t read_u32(const char* p) noexcept {
  std::uint32_t v;
  std::memcpy(&v, p, 4);  // the little-endian port; every supported host is little-endian
  return v;
}

void put_u32(std::string& out, std::uint32_t v) {
  char b[4];
  std::memcpy(b, &v, 4);
  out.append(b, 4);
}

/// One start or end tag of the XML and its attributes.
struct Tag {
  std::string name;
  bool end = false, self_closing = false;
  std::map<std::string, std::string> attributes;
  std::size_t offset = 0;
};

std::string decode_entities(std::string_view s) {
  std::string out;
  for (std::size_t i = 0; i < s.size(); ++i) {
    if (s[i] != '&') {
      out += s[i];
      continue;
    }
    static const std::pair<const char*, char> kEntities[] = {
        {"&amp;", '&'}, {"&lt;", '<'}, {"&gt;", '>'}, {"&quot;", '"'}, {"&apos;", '\''}};
    bool done = false;
    for (const auto& [e, c] : kEntities)
      if (s.substr(i, std::strlen(e)) == e) {
        out += c;
        i += std::strlen(e) - 1;
        done = true;
        break;
      }
    if (!done) out += '&';
  }
  return out;
}

/// Reads the tags of an XML text one at a time, in order (text, comments, declarations
/// skipped): what it holds is one tag, whatever the size of the text.
class TagReader {
 public:
  explicit TagReader(std::string_view xml) : xml_(xml) {}
  /// The next tag into `t` (reused); false at the end of the text.
  bool next(Tag& t);

 private:
  std::string_view xml_;
  std::size_t i_ = 0;
};

bool TagReader::next(Tag& t) {
  const std::string_view xml = xml_;
  std::size_t& i = i_;
  auto fail = [&](const std::string& what, std::size_t at) {
    throw std::runtime_error("QTM skeleton XML, byte " + std::to_string(at) + ": " + what);
  };
  while ((i = xml.find('<', i)) != std::string_view::npos) {
    const std::size_t start = i;
    if (xml.substr(i, 4) == "<!--") {
      const auto e = xml.find("-->", i + 4);
      if (e == std::string_view::npos) fail("unterminated comment", start);
      i = e + 3;
      continue;
    }
    if (xml.substr(i, 2) == "<?" || xml.substr(i, 2) == "<!") {
      const auto e = xml.find('>', i);
      if (e == std::string_view::npos) fail("unterminated declaration", start);
      i = e + 1;
      continue;
    }
    t.offset = start;
    t.end = t.self_closing = false;
    t.attributes.clear();
    ++i;
    if (i < xml.size() && xml[i] == '/') {
      t.end = true;
      ++i;
    }
    const std::size_t name_start = i;
    while (i < xml.size() && !std::strchr(" \t\r\n/>", xml[i])) ++i;
    t.name.assign(xml.substr(name_start, i - name_start));
    if (t.name.empty()) fail("a tag without a name", start);
    while (true) {
      while (i < xml.size() && std::strchr(" \t\r\n", xml[i])) ++i;
      if (i >= xml.size()) fail("unterminated <" + t.name + ">", start);
      if (xml[i] == '>') {
        ++i;
        break;
      }
      if (xml[i] == '/' && i + 1 < xml.size() && xml[i + 1] == '>') {
        t.self_closing = true;
        i += 2;
        break;
      }
      const std::size_t a = i;
      while (i < xml.size() && !std::strchr(" \t\r\n=/>", xml[i])) ++i;
      const std::string_view attr = xml.substr(a, i - a);
      while (i < xml.size() && std::strchr(" \t\r\n", xml[i])) ++i;
      if (attr.empty() || i >= xml.size() || xml[i] != '=')
        fail("attribute '" + std::string(attr) + "' of <" + t.name + "> has no value", a);
      ++i;
      while (i < xml.size() && std::strchr(" \t\r\n", xml[i])) ++i;
      if (i >= xml.size() || (xml[i] != '"' && xml[i] != '\''))
        fail("attribute '" + std::string(attr) + "' of <" + t.name + "> is not quoted", a);
      const char q = xml[i++];
      const auto e = xml.find(q, i);
      if (e == std::string_view::npos) fail("unterminated value of '" + std::string(attr) + "'", a);
      t.attributes[std::string(attr)] = decode_entities(xml.substr(i, e - i));
      i = e + 1;
    }
    return true;
  }
  return false;
}

std::uint32_t parse_id(const Tag& t, const std::string& attr) {
  const auto it = t.attributes.find(attr);
  if (it == t.attributes.end())
    throw std::runtime_error("QTM skeleton XML, byte " + std::to_string(t.offset) + ": <" + t.name +
                             "> has no " + attr);
  std::uint32_t v = 0;
  const auto& s = it->second;
  const auto r = std::from_chars(s.data(), s.data() + s.size(), v);
  if (r.ec != std::errc() || r.ptr != s.data() + s.size())
    throw std::runtime_error("QTM skeleton XML, byte " + std::to_string(t.offset) + ": " + attr +
                             " '" + s + "' of <" + t.name + "> is not a number 0.." +
                             std::to_string(UINT32_MAX));
  return v;
}

}  // namespace

std::string_view Packet::text() const {
  const auto n = payload.find('\0');
  return std::string_view(payload).substr(0, n);
}

std::string encode_packet(PacketType type, std::string_view payload) {
  std::string out;
  out.reserve(kHeaderBytes + payload.size());
  put_u32(out, std::uint32_t(kHeaderBytes + payload.size()));
  put_u32(out, std::uint32_t(type));
  out.append(payload);
  return out;
}

std::string encode_command(std::string_view text) {
  std::string p(text);
  p += '\0';
  return encode_packet(PacketType::command, p);
}

void PacketReader::append(std::string_view bytes) {
  if (pos_ > 0 && pos_ == buf_.size()) {
    buf_.clear();
    pos_ = 0;
  } else if (pos_ > (1u << 20)) {
    buf_.erase(0, pos_);
    pos_ = 0;
  }
  buf_.append(bytes);
}

std::optional<Packet> PacketReader::next() {
  if (!broken_.empty() || buf_.size() - pos_ < kHeaderBytes) return std::nullopt;
  const std::uint32_t size = read_u32(buf_.data() + pos_);
  if (size < kHeaderBytes || size > kMaxPacketBytes) {
    broken_ = "a packet of " + std::to_string(size) + " bytes (a packet is " +
              std::to_string(kHeaderBytes) + ".." + std::to_string(kMaxPacketBytes) +
              "): the stream's framing is lost";
    return std::nullopt;
  }
  if (buf_.size() - pos_ < size) return std::nullopt;
  Packet p;
  p.type = PacketType(read_u32(buf_.data() + pos_ + 4));
  p.payload.assign(buf_, pos_ + kHeaderBytes, size - kHeaderBytes);
  pos_ += size;
  return p;
}

std::vector<SkeletonDef> parse_skeleton_parameters(std::string_view xml) {
  std::vector<SkeletonDef> out;
  TagReader tags(xml);
  Tag t;
  std::size_t segments = 0;  // in all skeletons
  bool in_skeleton = false;
  std::vector<std::uint32_t> open_segments;  // enclosing <Segment> ids (nested form)
  std::set<std::uint32_t> ids;
  std::size_t skeleton_offset = 0;
  auto finish = [&] {
    // every Parent_ID must name a segment of the same skeleton
    for (const auto& s : out.back().segments)
      if (s.parent_id && !ids.count(*s.parent_id))
        throw std::runtime_error("QTM skeleton XML, byte " + std::to_string(skeleton_offset) +
                                 ": skeleton '" + out.back().name + "': segment '" + s.name +
                                 "' has Parent_ID " + std::to_string(*s.parent_id) +
                                 ", which is no segment of it");
  };
  while (tags.next(t)) {
    if (t.name == "Skeleton") {
      if (t.end) {
        if (in_skeleton) finish();
        in_skeleton = false;
        continue;
      }
      if (out.size() >= kMaxDefinedSkeletons)
        throw std::runtime_error("QTM skeleton XML, byte " + std::to_string(t.offset) +
                                 ": more than " + std::to_string(kMaxDefinedSkeletons) +
                                 " skeletons: refused as no capture system's");
      const auto name = t.attributes.find("Name");
      out.push_back(
          {name == t.attributes.end() ? "skeleton" + std::to_string(out.size() + 1) : name->second,
           {}});
      in_skeleton = !t.self_closing;
      open_segments.clear();
      ids.clear();
      skeleton_offset = t.offset;
      continue;
    }
    if (!in_skeleton || t.name != "Segment") continue;
    if (t.end) {
      if (!open_segments.empty()) open_segments.pop_back();
      continue;
    }
    if (out.back().segments.size() >= kMaxSegmentsPerSkeleton || segments >= kMaxSegments)
      throw std::runtime_error(
          "QTM skeleton XML, byte " + std::to_string(t.offset) + ": skeleton '" + out.back().name +
          "' " +
          (segments >= kMaxSegments
               ? "brings the definition past " + std::to_string(kMaxSegments) + " segments"
               : "has more than " + std::to_string(kMaxSegmentsPerSkeleton) + " segments") +
          ": refused as no capture system's");
    ++segments;
    SegmentDef s;
    s.id = parse_id(t, "ID");
    const auto name = t.attributes.find("Name");
    s.name = name == t.attributes.end() ? "segment" + std::to_string(s.id) : name->second;
    if (t.attributes.count("Parent_ID"))
      s.parent_id = parse_id(t, "Parent_ID");
    else if (!open_segments.empty())
      s.parent_id = open_segments.back();
    if (!ids.insert(s.id).second)
      throw std::runtime_error("QTM skeleton XML, byte " + std::to_string(t.offset) +
                               ": skeleton '" + out.back().name + "' has segment ID " +
                               std::to_string(s.id) + " twice");
    out.back().segments.push_back(std::move(s));
    if (!t.self_closing) open_segments.push_back(out.back().segments.back().id);
  }
  if (in_skeleton) throw std::runtime_error("QTM skeleton XML: <Skeleton> is not closed");
  return out;
}

Parsed parse_data(std::string_view p, DataFrame& out) {
  constexpr std::size_t kFrameHeader = 16;  // timestamp u64, frame number, component count
  if (p.size() < kFrameHeader)
    return Parsed::failure("data packet of " + std::to_string(p.size()) +
                           " bytes, shorter than its header");
  std::memcpy(&out.timestamp_us, p.data(), 8);
  out.frame_number = read_u32(p.data() + 8);
  const std::uint32_t components = read_u32(p.data() + 12);
  out.has_skeletons = false;
  std::size_t at = kFrameHeader;
  for (std::uint32_t c = 0; c < components; ++c) {
    if (p.size() - at < 8)
      return Parsed::failure("component " + std::to_string(c) + " of " +
                             std::to_string(components) + " starts past the packet's end");
    const std::uint32_t size = read_u32(p.data() + at);
    const std::uint32_t type = read_u32(p.data() + at + 4);
    if (size < 8 || size > p.size() - at)
      return Parsed::failure("component " + std::to_string(c) + " (type " + std::to_string(type) +
                             ") of " + std::to_string(size) + " bytes does not fit the " +
                             std::to_string(p.size() - at) + " bytes left");
    if (type == kSkeletonComponent) {
      const std::string_view comp = p.substr(at + 8, size - 8);
      if (comp.size() < 4) return Parsed::failure("skeleton component without its skeleton count");
      const std::uint32_t skeletons = read_u32(comp.data());
      // each skeleton takes at least its 4-byte segment count
      if (skeletons > (comp.size() - 4) / 4)
        return Parsed::failure("skeleton component claims " + std::to_string(skeletons) +
                               " skeletons in " + std::to_string(comp.size()) + " bytes");
      out.skeletons.resize(skeletons);
      std::size_t q = 4;
      for (std::uint32_t s = 0; s < skeletons; ++s) {
        if (comp.size() - q < 4)
          return Parsed::failure("skeleton " + std::to_string(s) +
                                 " starts past the component's end");
        const std::uint32_t segments = read_u32(comp.data() + q);
        q += 4;
        if (segments > (comp.size() - q) / 32)
          return Parsed::failure("skeleton " + std::to_string(s) + " claims " +
                                 std::to_string(segments) + " segments, " +
                                 std::to_string(comp.size() - q) + " bytes left");
        auto& v = out.skeletons[s];
        v.resize(segments);
        for (std::uint32_t k = 0; k < segments; ++k, q += 32) {
          v[k].id = read_u32(comp.data() + q);
          std::memcpy(v[k].position, comp.data() + q + 4, 12);
          std::memcpy(v[k].rotation, comp.data() + q + 16, 16);
        }
      }
      if (q != comp.size())
        return Parsed::failure("skeleton component of " + std::to_string(comp.size()) +
                               " bytes has " + std::to_string(comp.size() - q) +
                               " bytes after its last segment");
      out.has_skeletons = true;
    }
    at += size;
  }
  if (!out.has_skeletons) out.skeletons.clear();
  return {};
}

}  // namespace kinespec::bridge::qtm
