#pragma once
/// \file parsed.hpp
/// The outcome of reading a vendor's message into an out-parameter whose buffers are reused:
/// true when it was read, else false with what was wrong. Reads as success, as cppzmq's
/// optionals do: `if (const auto r = qtm::parse_data(p, frame); !r) log(r.error());`,
/// `ASSERT_TRUE(qtm::parse_data(p, frame))`.

#include <string>
#include <utility>

namespace kinespec::bridge {

class [[nodiscard]] Parsed {
 public:
  Parsed() = default;  ///< read
  [[nodiscard]] static Parsed failure(std::string why) {
    Parsed p;
    p.why_ = why.empty() ? std::string("malformed") : std::move(why);
    return p;
  }
  explicit operator bool() const noexcept { return why_.empty(); }
  /// What was wrong ("" when it was read).
  [[nodiscard]] const std::string& error() const noexcept { return why_; }

 private:
  std::string why_;
};

}  // namespace kinespec::bridge
