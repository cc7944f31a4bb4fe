#pragma once
/// \file atomic_file.hpp
/// A user's file replaced whole or not at all: the text goes to a temporary file beside it,
/// which is flushed to the disk and then renamed over the file. A failure (a full disk, a
/// write error, a text that cannot be made) leaves the old file as it was and no temporary one
/// behind: a failed `train -o room.json` never truncates a good room.json.

#include <string>
#include <string_view>
#include <sys/types.h>

namespace kinespec::stream {

/// Writes `text` to `path` atomically (a temporary file in the same folder, fsync, rename),
/// the new file with `mode`. Throws std::runtime_error naming the path and what failed.
void write_file_atomically(const std::string& path, std::string_view text, mode_t mode = 0644);

}  // namespace kinespec::stream
