#pragma once
/// \file stream_ids.hpp
/// The ids a bridge gives what it sends: a stream id per skeleton, a session id per session.

#include <cstdint>
#include <string>

namespace kinespec::bridge {

/// A stream id from a prefix and a system's skeleton name: characters outside
/// [A-Za-z0-9_.:-] become '_', at most 64.
[[nodiscard]] std::string stream_id_of(const std::string& prefix, const std::string& name);
/// A random session id (a new connection, a restarted measurement).
[[nodiscard]] std::uint32_t random_session();

}  // namespace kinespec::bridge
