#pragma once
// Whitespace tokenizer with line numbers, shared by the BVH and ASF/AMC readers.
#include <charconv>
#include <cstdint>
#include <cmath>
#include <string>
#include <string_view>

#include "readers.hpp"

namespace kinespec::mocap::detail {

class Scanner {
 public:
  Scanner(std::string_view text, std::string name) : text_(text), name_(std::move(name)) {}

  /// Next whitespace-separated token, or empty at the end. Newlines are whitespace.
  std::string_view next() {
    skip_space(true);
    const std::size_t b = pos_;
    while (pos_ < text_.size() && !is_space(text_[pos_])) ++pos_;
    token_line_ = line_;
    return text_.substr(b, pos_ - b);
  }
  /// Next token on the current line only, or empty at the end of the line.
  std::string_view next_on_line() {
    skip_space(false);
    if (pos_ < text_.size() && (text_[pos_] == '\n' || text_[pos_] == '\r')) return {};
    return next();
  }
  /// The rest of the current line (trimmed), consuming the newline.
  std::string_view rest_of_line() {
    skip_space(false);
    const std::size_t b = pos_;
    while (pos_ < text_.size() && text_[pos_] != '\n') ++pos_;
    std::size_t e = pos_;
    while (e > b && (text_[e - 1] == '\r' || text_[e - 1] == ' ' || text_[e - 1] == '\t')) --e;
    token_line_ = line_;
    return text_.substr(b, e - b);
  }
  bool at_end() {
    skip_space(true);
    return pos_ >= text_.size();
  }
  /// Skips to the start of the next line.
  void skip_line() {
    while (pos_ < text_.size() && text_[pos_] != '\n') ++pos_;
  }
  [[nodiscard]] std::size_t line() const { return token_line_; }
  /// Bytes not read yet: what bounds the work a count in the file may ask for.
  [[nodiscard]] std::size_t remaining() const { return text_.size() - pos_; }
  [[nodiscard]] std::size_t current_line() const { return line_; }
  [[nodiscard]] const std::string& name() const { return name_; }

  [[noreturn]] void fail(const std::string& what) const {
    throw ParseError(name_ + ":" + std::to_string(token_line_) + ": " + what);
  }
  [[noreturn]] void fail_token(std::string_view tok, const std::string& expected) const {
    if (tok.empty())
      fail("unexpected end of " + std::string(line_ > token_line_ ? "line" : "file") +
           ", expected " + expected);
    fail("'" + std::string(tok.substr(0, 40)) + "': expected " + expected);
  }
  void expect(std::string_view want) {
    const auto t = next();
    if (t != want) {
      std::string quoted(1,
                         '\'');  // built stepwise: GCC 12 warns falsely (-Wrestrict) on a + chain
      quoted.append(want);
      quoted.push_back('\'');
      fail_token(t, quoted);
    }
  }
  double number(std::string_view tok, const char* what = "a number") const {
    double v = 0;
    const char* b = tok.data();
    const char* e = b + tok.size();
    if (!tok.empty() && *b == '+') ++b;
    auto [p, ec] = std::from_chars(b, e, v);
    if (tok.empty() || ec != std::errc() || p != e) fail_token(tok, what);
    if (!std::isfinite(v)) fail("'" + std::string(tok) + "': not a finite number");
    return v;
  }
  double next_number(const char* what = "a number") { return number(next(), what); }

 private:
  static bool is_space(char c) {
    return c == ' ' || c == '\t' || c == '\r' || c == '\n' || c == '\f' || c == '\v';
  }
  void skip_space(bool newlines) {
    while (pos_ < text_.size()) {
      const char c = text_[pos_];
      if (c == '\n') {
        if (!newlines) return;
        ++line_;
      } else if (!is_space(c)) {
        return;
      }
      ++pos_;
    }
  }
  std::string_view text_;
  std::string name_;
  std::size_t pos_ = 0;
  std::size_t line_ = 1;
  std::size_t token_line_ = 1;
};

/// A clip file is at most this big (a BVH of 64 joints at 120 Hz for an hour is ~200 MB).
inline constexpr std::uintmax_t kMaxClipFileBytes = 512ull << 20;

/// The text of a clip file: a regular file of at most kMaxClipFileBytes, else ParseError
/// naming the path and why.
std::string read_file(const std::string& path);

}  // namespace kinespec::mocap::detail
