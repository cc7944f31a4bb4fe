#pragma once
/// \file recording.hpp
/// .kspec recordings. A file is an 8-byte header, "KSPECRC" followed by the format version as
/// one ASCII digit, then records.
///
/// Version 2 (written since 0.3): each record is
///   marker "\xE5kR\x1D" (4 bytes) | payload length (u32 LE) | CRC-32C of length+payload (u32 LE)
///   | payload: a wire::RecordEntry (receive time + the envelope exactly as received).
/// The marker and checksum let a reader step over a damaged record: it reports the damaged byte
/// range and resumes at the next record whose marker, length and checksum agree.
///
/// Version 1: each record a base-128 varint length and the RecordEntry; no checksum, so a reader
/// stops at the first record that does not parse. Still read (old recordings replay).
///
/// Append-only; the records added are handed to the kernel with one write() per flush() (the
/// node and the recorder flush once per receive round), so a recorder killed at any point
/// leaves every record of the rounds before intact, and at worst a torn last record.

#include <cstdint>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "kinespec.pb.h"

namespace kinespec::stream {

inline constexpr char kRecordingMagicV1[8] = {'K', 'S', 'P', 'E', 'C', 'R', 'C', '1'};
inline constexpr char kRecordingMagic[8] = {'K', 'S', 'P', 'E', 'C', 'R', 'C', '2'};
inline constexpr char kRecordMarker[4] = {'\xE5', 'k', 'R', '\x1D'};
inline constexpr std::size_t kRecordHeaderBytes = 12;  ///< marker, length, checksum
/// A record longer than this is damage: an envelope is at most kMaxMessageBytes (65000; what
/// is longer is never recorded) plus the RecordEntry framing. The bound also bounds the work of
/// resynchronising: each candidate marker costs at most one checksum of this many bytes.
inline constexpr std::uint32_t kMaxRecordPayload = 65536;

/// Owns the file descriptor (move-only). Not thread-safe.
class RecordingWriter {
 public:
  /// Creates or truncates `path` and writes the header. Throws std::runtime_error naming the path.
  explicit RecordingWriter(const std::string& path);
  ~RecordingWriter();
  RecordingWriter(RecordingWriter&& o) noexcept;
  RecordingWriter& operator=(RecordingWriter&&) = delete;
  RecordingWriter(const RecordingWriter&) = delete;
  RecordingWriter& operator=(const RecordingWriter&) = delete;

  /// Adds one record holding `envelope` (the serialised Envelope exactly as received) to a
  /// buffer that flush() writes with one write() call.
  void add(std::uint64_t receive_time_ns, std::string_view envelope);
  /// Writes what add() buffered. Throws std::runtime_error on an I/O error (a full disk): the
  /// file is cut back to where this flush began (no record is left in part: once space
  /// returns, the records after the gap follow whole ones) and everything buffered stays
  /// buffered until discard().
  void flush();
  /// Drops what is buffered; returns how many records and bytes that was.
  std::pair<std::uint64_t, std::uint64_t> discard() noexcept;
  /// fsync()s the file.
  void sync();
  [[nodiscard]] std::uint64_t records() const noexcept { return records_ - pending_records_; }
  /// The file's size once everything added is flushed (header included).
  [[nodiscard]] std::uint64_t bytes() const noexcept { return bytes_ + pending_.size(); }
  /// The file's size now (header included).
  [[nodiscard]] std::uint64_t bytes_written() const noexcept { return bytes_; }

 private:
  int fd_ = -1;
  std::string path_;
  std::string head_, pending_;
  std::uint64_t records_ = 0, pending_records_ = 0;
  std::uint64_t bytes_ = sizeof kRecordingMagic;  // written so far
};

/// A byte range [begin, end) of a recording that held no readable record.
struct DamagedRange {
  std::uint64_t begin = 0, end = 0;
  std::size_t records_before = 0;  ///< whole records read before it
  std::string what;                ///< why the record at `begin` was refused
};

/// What reading a recording found besides its records.
struct RecordingScan {
  int version = 0;
  std::uint64_t file_bytes = 0;
  std::size_t records_read = 0;  ///< whole records
  /// Every damaged range, in file order (empty for an intact file). In version 1 only the last
  /// can be damaged: the reader cannot find records after it.
  std::vector<DamagedRange> damaged;
  /// Bytes of the whole records read (headers included): with the damaged ranges and the
  /// file header they add up to file_bytes.
  std::uint64_t record_bytes = 0;
  /// One line per damaged range and a summary, each starting with `name` (empty if intact).
  [[nodiscard]] std::vector<std::string> problems(const std::string& name) const;
};

/// A recording's records, in memory.
struct Recording : RecordingScan {
  std::vector<wire::RecordEntry> entries;
};

/// Where a whole record lies in its file, and what a replay schedules it by.
struct RecordPlace {
  std::uint64_t offset = 0;  ///< of the RecordEntry (after a version 2 record's header)
  std::uint32_t bytes = 0;   ///< the RecordEntry's length
  std::uint64_t receive_time_ns = 0;
  bool frame = false;  ///< the envelope holds a frame (else a description)
};

/// A recording's records by place (32 bytes a record, whatever the file's size).
struct RecordingIndex : RecordingScan {
  std::vector<RecordPlace> records;
};

/// Parses a recording held in memory; `name` (the file's path) only names it in errors. Throws
/// std::runtime_error if the header is not a kinespec recording of a known version; damage after
/// the header is reported in `damaged`, never thrown.
[[nodiscard]] Recording parse_recording(std::string_view bytes, const std::string& name);

/// Reads and parses a whole file. Throws std::runtime_error if it cannot be opened.
[[nodiscard]] Recording read_recording(const std::string& path);

/// Reads a file once and says where its whole records are, holding no more of the file than a
/// few MiB at a time (a replay of a recording of hours needs its index, not its bytes).
/// Throws as read_recording does.
[[nodiscard]] RecordingIndex index_recording(const std::string& path);

/// Reads the records an index names from their file, one at a time. Not thread-safe.
class RecordReader {
 public:
  explicit RecordReader(const std::string& path);  ///< throws naming the file
  ~RecordReader();
  RecordReader(const RecordReader&) = delete;
  RecordReader& operator=(const RecordReader&) = delete;
  /// The record at `r` into `out`. Throws std::runtime_error naming the file and the byte when
  /// it cannot be read or no longer parses (the file changed since it was indexed).
  void read(const RecordPlace& r, wire::RecordEntry& out);

 private:
  int fd_ = -1;
  std::string path_;
  std::string buf_;
};

}  // namespace kinespec::stream
