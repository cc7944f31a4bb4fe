#pragma once
/// \file recording.hpp
/// .kspec recordings: the 8-byte magic "KSPECRC1", then records, each a varint length followed
/// by that many bytes of a wire::RecordEntry (receive time + the envelope as received).
/// Append-only; the records added are handed to the kernel with one write() per flush() (the
/// node and the recorder flush once per receive round), so a recorder killed at any point
/// leaves every record of the rounds before intact, and at worst a torn last record, which the
/// reader reports and skips.

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "kinespec.pb.h"

namespace kinespec::stream {

inline constexpr char kRecordingMagic[8] = {'K', 'S', 'P', 'E', 'C', 'R', 'C', '1'};

/// Owns the file descriptor (move-only). Not thread-safe.
class RecordingWriter {
 public:
  /// Creates or truncates `path` and writes the magic. Throws std::runtime_error naming the path.
  explicit RecordingWriter(const std::string& path);
  ~RecordingWriter();
  RecordingWriter(RecordingWriter&& o) noexcept;
  RecordingWriter& operator=(RecordingWriter&&) = delete;
  RecordingWriter(const RecordingWriter&) = delete;
  RecordingWriter& operator=(const RecordingWriter&) = delete;

  /// Adds one record holding `envelope` (the serialised Envelope exactly as received) to a
  /// buffer that flush() writes with one write() call.
  void add(std::uint64_t receive_time_ns, std::string_view envelope);
  /// Writes what add() buffered. Throws std::runtime_error on an I/O error.
  void flush();
  /// fsync()s the file.
  void sync();
  [[nodiscard]] std::uint64_t records() const noexcept { return records_; }
  /// The file's size once everything added is flushed (magic included).
  [[nodiscard]] std::uint64_t bytes() const noexcept { return bytes_ + pending_.size(); }

 private:
  int fd_ = -1;
  std::string path_;
  std::string head_, pending_;
  std::uint64_t records_ = 0;
  std::uint64_t bytes_ = sizeof kRecordingMagic;  // written so far
};

struct Recording {
  std::vector<wire::RecordEntry> entries;
  /// Empty if the file ended cleanly; otherwise what was wrong at the end ("torn record at byte
  /// N: ..."). The entries before it are complete.
  std::string tail_problem;
};

/// Reads a whole recording. Throws std::runtime_error if the file cannot be opened or does not
/// start with the magic; a torn or corrupt tail is reported in tail_problem, not thrown.
[[nodiscard]] Recording read_recording(const std::string& path);

}  // namespace kinespec::stream
