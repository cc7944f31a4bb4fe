#include "text.hpp"

#include <cstdint>
#include <cstdio>

namespace kinespec::stream {

namespace {

/// The length of the well-formed UTF-8 character at s[i], 0 if there is none there.
std::size_t utf8_char(std::string_view s, std::size_t i) noexcept {
  const auto b = [&](std::size_t k) { return static_cast<unsigned char>(s[i + k]); };
  const auto cont = [&](std::size_t k) { return i + k < s.size() && (b(k) & 0xC0) == 0x80; };
  const unsigned char c = b(0);
  if (c < 0x80) return 1;
  if (c >= 0xC2 && c <= 0xDF) return cont(1) ? 2 : 0;
  if (c >= 0xE0 && c <= 0xEF) {
    if (!cont(1) || !cont(2)) return 0;
    if (c == 0xE0 && b(1) < 0xA0) return 0;   // overlong
    if (c == 0xED && b(1) >= 0xA0) return 0;  // a surrogate
    return 3;
  }
  if (c >= 0xF0 && c <= 0xF4) {
    if (!cont(1) || !cont(2) || !cont(3)) return 0;
    if (c == 0xF0 && b(1) < 0x90) return 0;   // overlong
    if (c == 0xF4 && b(1) >= 0x90) return 0;  // above U+10FFFF
    return 4;
  }
  return 0;  // a continuation byte alone, C0/C1 (overlong), F5..FF
}

/// A C1 control character (U+0080..U+009F: C2 80..C2 9F).
bool c1_control(std::string_view s, std::size_t i, std::size_t n) noexcept {
  return n == 2 && static_cast<unsigned char>(s[i]) == 0xC2 &&
         static_cast<unsigned char>(s[i + 1]) < 0xA0;
}

}  // namespace

bool valid_utf8(std::string_view s) noexcept {
  for (std::size_t i = 0; i < s.size();) {
    const std::size_t n = utf8_char(s, i);
    if (!n) return false;
    i += n;
  }
  return true;
}

std::string printable(std::string_view s, std::size_t max_bytes) {
  std::string out;
  const std::size_t end = s.size() > max_bytes ? max_bytes : s.size();
  for (std::size_t i = 0; i < end;) {
    std::size_t n = utf8_char(s, i);
    if (n && i + n > end) break;  // (a character cut by the limit)
    const auto c = static_cast<unsigned char>(s[i]);
    if (n == 1 && c == '\\') {
      out += "\\\\";
    } else if (!n || (n == 1 && (c < 0x20 || c == 0x7F)) || c1_control(s, i, n)) {
      const std::size_t bytes = n ? n : 1;
      for (std::size_t k = 0; k < bytes; ++k) {
        char hex[5];
        std::snprintf(hex, sizeof hex, "\\x%02x", static_cast<unsigned char>(s[i + k]));
        out += hex;
      }
      n = bytes;
    } else {
      out.append(s.substr(i, n));
    }
    i += n;
  }
  if (end < s.size()) out += "...";
  return out;
}

std::string name_problem(std::string_view name, std::string_view what, std::size_t max_bytes) {
  const char* why = nullptr;
  if (name.empty())
    why = "it is empty";
  else if (name.size() > max_bytes)
    why = "it is longer than the limit";
  else if (!valid_utf8(name))
    why = "it is not UTF-8 text";
  else
    for (std::size_t i = 0; i < name.size() && !why; ++i) {
      const auto c = static_cast<unsigned char>(name[i]);
      if (c < 0x20 || c == 0x7F || (c == 0xC2 && i + 1 < name.size() &&
                                    static_cast<unsigned char>(name[i + 1]) < 0xA0))
        why = "it holds a control character";
    }
  if (!why) return "";
  std::string out(what);
  out += " '";
  out += printable(name);
  out += "' is refused: ";
  out += why;
  if (name.size() > max_bytes) out += " of " + std::to_string(max_bytes) + " bytes";
  return out;
}

}  // namespace kinespec::stream
