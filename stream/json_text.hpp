#pragma once
/// \file json_text.hpp
/// JSON written so that it never throws for the text it holds: a string that is not UTF-8
/// (which nlohmann's dump() refuses with an exception) has its bad bytes replaced by U+FFFD.
/// Names are checked where they enter (text.hpp); this is the last guard, so that an answer
/// is never a raw library error and a dashboard never stops on a bad byte.

#include <nlohmann/json.hpp>
#include <string>

namespace kinespec::stream {

[[nodiscard]] inline std::string json_text(const nlohmann::json& j, int indent = -1) {
  return j.dump(indent, ' ', false, nlohmann::json::error_handler_t::replace);
}

}  // namespace kinespec::stream
