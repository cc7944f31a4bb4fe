#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string_view>
#include <unordered_set>

#include "readers.hpp"
#include "text_scanner.hpp"

namespace kinespec::mocap {

namespace detail {
std::string read_file(const std::string& path) {
  // Only a regular file, and of a size a clip can have: a FIFO named .bvh would block for
  // ever, a link to /dev/zero read until memory ran out, a 2 GB sparse file take 4 GB and 50 s.
  std::error_code ec;
  const auto status = std::filesystem::status(path, ec);
  if (ec) throw ParseError(path + ": cannot open: " + ec.message());
  if (!std::filesystem::is_regular_file(status))
    throw ParseError(path + ": not a regular file (a clip is read from a file, not a device, "
                            "FIFO or folder)");
  const auto size = std::filesystem::file_size(path, ec);
  if (!ec && size > kMaxClipFileBytes)
    throw ParseError(path + ": " + std::to_string(size >> 20) + " MiB, over the " +
                     std::to_string(kMaxClipFileBytes >> 20) +
                     " MiB a clip file may be (hours of capture: split it)");
  std::ifstream in(path, std::ios::binary);
  if (!in) throw ParseError(path + ": cannot open");
  std::string text(std::size_t(size), '\0');
  in.read(text.data(), std::streamsize(text.size()));
  text.resize(std::size_t(in.gcount()));
  // (it may have grown since: what is past its size then is left unread)
  return text;
}
}  // namespace detail

namespace {

using detail::Scanner;

Channel parse_channel(Scanner& s, std::string_view t) {
  if (t == "Xposition") return Channel::x_position;
  if (t == "Yposition") return Channel::y_position;
  if (t == "Zposition") return Channel::z_position;
  if (t == "Xrotation") return Channel::x_rotation;
  if (t == "Yrotation") return Channel::y_rotation;
  if (t == "Zrotation") return Channel::z_rotation;
  s.fail_token(t, "a channel name (Xposition ... Zrotation)");
}

// Parses the body `{ OFFSET ... CHANNELS ... JOINT ... End Site ... }` of joint `index`.
void parse_joint_body(Scanner& s, Skeleton& sk, int index, int depth) {
  if (depth > 256) s.fail("hierarchy nested deeper than 256 levels");
  s.expect("{");
  bool have_offset = false;
  for (;;) {
    const auto t = s.next();
    if (t == "}") break;
    if (t == "OFFSET") {
      for (int a = 0; a < 3; ++a)
        sk.joints[std::size_t(index)].offset[a] = s.next_number("an OFFSET value");
      have_offset = true;
    } else if (t == "CHANNELS") {
      const auto nt = s.next();
      const double n = s.number(nt, "a channel count");
      if (n < 0 || n > 6 || n != std::floor(n)) s.fail_token(nt, "a channel count 0..6");
      for (int c = 0; c < int(n); ++c)
        sk.joints[std::size_t(index)].channels.push_back(parse_channel(s, s.next()));
    } else if (t == "JOINT") {
      const auto name = s.next();
      if (name.empty() || name == "{") s.fail_token(name, "a joint name");
      Joint j;
      j.name = std::string(name);
      j.parent = index;
      sk.joints.push_back(j);
      parse_joint_body(s, sk, int(sk.joints.size() - 1), depth + 1);
    } else if (t == "End") {
      s.expect("Site");
      Joint j;
      j.name = sk.joints[std::size_t(index)].name + "_end";
      j.parent = index;
      j.end_site = true;
      sk.joints.push_back(j);
      const int e = int(sk.joints.size() - 1);
      s.expect("{");
      s.expect("OFFSET");
      for (int a = 0; a < 3; ++a)
        sk.joints[std::size_t(e)].offset[a] = s.next_number("an OFFSET value");
      s.expect("}");
    } else {
      s.fail_token(t, "OFFSET, CHANNELS, JOINT, End Site or '}'");
    }
  }
  if (!have_offset) s.fail("joint '" + sk.joints[std::size_t(index)].name + "' has no OFFSET");
}

}  // namespace

Clip parse_bvh(const std::string& text, const std::string& name) {
  Scanner s(text, name);
  Clip clip;
  clip.format = "bvh";
  clip.source = name;
  clip.units = "file units";
  s.expect("HIERARCHY");
  s.expect("ROOT");
  const auto root = s.next();
  if (root.empty()) s.fail_token(root, "the root joint's name");
  clip.skeleton.joints.push_back(
      Joint{std::string(root), -1, {}, Eigen::Matrix3d::Identity(), {}, false});
  parse_joint_body(s, clip.skeleton, 0, 0);
  {
    // names must be unique: profiles and streams address joints by name (a hash set: a
    // pairwise check took 15 s for 100000 joints)
    std::unordered_set<std::string_view> seen;
    for (const auto& j : clip.skeleton.joints)
      if (!seen.insert(j.name).second) s.fail("joint name '" + j.name + "' appears twice");
  }
  s.expect("MOTION");
  s.expect("Frames:");
  const auto ft = s.next();
  const double frames = s.number(ft, "a frame count");
  if (frames < 1 || frames != std::floor(frames)) s.fail_token(ft, "a frame count >= 1");
  // Every channel value takes at least two bytes ("0 "): a count the rest of the file cannot
  // hold is refused before anything is allocated (a 208-byte file claiming 10^8 frames took
  // 4.7 GB; 2^62 frames overflowed frames x channels and wrote past the buffer).
  const std::size_t nch_check = std::max<std::size_t>(1, clip.skeleton.channel_count());
  if (frames > double(s.remaining() / 2 / nch_check) + 1)
    s.fail("Frames: " + std::string(ft) + " cannot fit in the " + std::to_string(s.remaining()) +
           " bytes left for " + std::to_string(nch_check) +
           " channel values per frame (truncated file or wrong count?)");
  s.expect("Frame");
  s.expect("Time:");
  const auto tt = s.next();
  clip.frame_time_s = s.number(tt, "a frame time in seconds");
  if (clip.frame_time_s <= 0) s.fail_token(tt, "a frame time > 0");
  clip.frames = static_cast<std::size_t>(frames);
  const std::size_t nch = clip.skeleton.channel_count();
  clip.values.resize(clip.frames * nch);
  s.skip_line();
  for (std::size_t f = 0; f < clip.frames; ++f) {
    if (s.at_end()) {
      s.fail("MOTION data ends after " + std::to_string(f) + " of " + std::to_string(clip.frames) +
             " frames (truncated file?)");
    }
    double* row = clip.values.data() + f * nch;
    for (std::size_t c = 0; c < nch; ++c) {
      const auto t = s.next_on_line();
      if (t.empty()) {
        s.fail("frame " + std::to_string(f + 1) + " has " + std::to_string(c) +
               " values, expected " + std::to_string(nch) + " (one per channel)");
      }
      row[c] = s.number(t, "a channel value");
    }
    const auto extra = s.next_on_line();
    if (!extra.empty()) {
      s.fail("frame " + std::to_string(f + 1) + " has more than " + std::to_string(nch) +
             " values (one per channel)");
    }
  }
  if (!s.at_end()) {
    const auto t = s.next();
    s.fail_token(t, "end of file after " + std::to_string(clip.frames) + " frames (Frames: says " +
                        std::to_string(clip.frames) + ")");
  }
  return clip;
}

Clip read_bvh(const std::string& path) { return parse_bvh(detail::read_file(path), path); }

}  // namespace kinespec::mocap
