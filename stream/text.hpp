#pragma once
/// \file text.hpp
/// Names that come from outside (movement labels, stream ids, file names, whatever a client
/// sends): whether they are UTF-8, and how to show them in an answer, a log line or on a
/// terminal without passing on bytes that are not text. An answer of the node or the dashboard
/// never echoes invalid UTF-8 (a JSON writer refuses it, a subscriber's parser too) nor a
/// terminal's control characters (an ANSI escape in a stream name would colour or clear a
/// user's terminal). Pure functions, any thread.

#include <cstddef>
#include <string>
#include <string_view>

namespace kinespec::stream {

/// True when `s` is well-formed UTF-8 (RFC 3629: no overlong forms, no surrogates, nothing
/// above U+10FFFF).
[[nodiscard]] bool valid_utf8(std::string_view s) noexcept;

/// `s` as printable text: each byte that is not part of a well-formed UTF-8 character, and
/// each control character (C0, DEL, C1), written as \xNN; a backslash as \\. Cut after
/// `max_bytes` of `s` with "..." (an attacker's megabyte name stays one line).
[[nodiscard]] std::string printable(std::string_view s, std::size_t max_bytes = 80);

/// Why `name` cannot be a name of this kind ("" if it can): empty, longer than `max_bytes`,
/// not UTF-8, or holding a control character. `what` names the kind in the answer ("a
/// movement name"); the name itself is shown printable().
[[nodiscard]] std::string name_problem(std::string_view name, std::string_view what,
                                       std::size_t max_bytes = 64);

}  // namespace kinespec::stream
