#include "recording.hpp"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <stdexcept>

#include "crc32c.hpp"
#include "wire.hpp"

namespace kinespec::stream {
namespace {

void put_u32(std::string& out, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) out.push_back(static_cast<char>((v >> (8 * i)) & 0xff));
}

std::uint32_t get_u32(const char* p) {
  std::uint32_t v = 0;
  for (int i = 0; i < 4; ++i) v |= std::uint32_t(static_cast<unsigned char>(p[i])) << (8 * i);
  return v;
}

std::string_view marker() { return {kRecordMarker, sizeof kRecordMarker}; }

/// Version 2: what is wrong with the record at `pos` (empty if it is whole, then `len` is its
/// payload length and `e` holds it).
std::string check_record(std::string_view d, std::size_t pos, std::uint32_t& len,
                         wire::RecordEntry& e) {
  const std::size_t left = d.size() - pos;
  if (left < kRecordHeaderBytes) return "torn record header (" + std::to_string(left) + " bytes)";
  if (d.substr(pos, 4) != marker()) return "no record marker";
  len = get_u32(d.data() + pos + 4);
  if (len > kMaxRecordPayload)
    return "length " + std::to_string(len) + " over the limit of " +
           std::to_string(kMaxRecordPayload);
  if (len > left - kRecordHeaderBytes)
    return "torn record (" + std::to_string(len) + " bytes announced, " +
           std::to_string(left - kRecordHeaderBytes) + " left)";
  const std::uint32_t crc = crc32c(d.substr(pos + 12, len), crc32c(d.substr(pos + 4, 4)));
  if (crc != get_u32(d.data() + pos + 8)) return "checksum mismatch";
  if (!e.ParseFromArray(d.data() + pos + 12, static_cast<int>(len)))
    return "checksum right but not a RecordEntry";
  return {};
}

/// Version 2: every whole record to `whole(payload offset, payload length, entry)`, every
/// damaged range into `scan.damaged`.
template <class Whole>
void scan_v2(std::string_view d, RecordingScan& scan, Whole&& whole) {
  std::size_t pos = sizeof kRecordingMagic;
  wire::RecordEntry e;
  while (pos < d.size()) {
    std::uint32_t len = 0;
    std::string what = check_record(d, pos, len, e);
    if (what.empty()) {
      whole(pos + kRecordHeaderBytes, len, e);
      ++scan.records_read;
      pos += kRecordHeaderBytes + len;
      scan.record_bytes += kRecordHeaderBytes + len;
      continue;
    }
    // Resynchronise: the next place where a marker starts a whole record.
    DamagedRange r{pos, d.size(), scan.records_read, std::move(what)};
    for (std::size_t at = d.find(marker(), pos + 1); at != std::string_view::npos;
         at = d.find(marker(), at + 1)) {
      if (check_record(d, at, len, e).empty()) {
        r.end = at;
        break;
      }
    }
    pos = r.end;
    scan.damaged.push_back(std::move(r));
  }
}

template <class Whole>
void scan_v1(std::string_view d, RecordingScan& scan, Whole&& whole) {
  std::size_t pos = sizeof kRecordingMagicV1;
  wire::RecordEntry e;
  while (pos < d.size()) {
    const std::size_t start = pos;
    std::uint64_t len = 0;
    auto fail = [&](std::string what) {
      scan.damaged.push_back({start, d.size(), scan.records_read,
                              std::move(what) + " (version 1 has no record markers: nothing "
                                                "after it can be found)"});
    };
    if (!read_varint(d, pos, len)) return fail("torn length prefix");
    if (len > d.size() - pos)
      return fail("torn record (" + std::to_string(len) + " bytes announced, " +
                  std::to_string(d.size() - pos) + " left)");
    if (!e.ParseFromArray(d.data() + pos, static_cast<int>(len))) return fail("does not parse");
    whole(pos, std::uint32_t(len), e);
    ++scan.records_read;
    scan.record_bytes += pos + len - start;
    pos += len;
  }
}

/// The version of the header of `d`, scanning its records with `whole` (throws on a header
/// that is no recording's).
template <class Whole>
void scan(std::string_view d, const std::string& name, RecordingScan& out, Whole&& whole) {
  out.file_bytes = d.size();
  if (d.size() >= 8 && d.substr(0, 8) == std::string_view(kRecordingMagic, 8)) {
    out.version = 2;
    scan_v2(d, out, whole);
  } else if (d.size() >= 8 && d.substr(0, 8) == std::string_view(kRecordingMagicV1, 8)) {
    out.version = 1;
    scan_v1(d, out, whole);
  } else if (d.size() >= 8 && d.substr(0, 7) == "KSPECRC") {
    throw std::runtime_error(name + ": kinespec recording of unknown version '" +
                             std::string(1, d[7]) + "' (this build reads 1 and 2)");
  } else {
    throw std::runtime_error(name + ": not a kinespec recording (no KSPECRC header)");
  }
}

/// A file mapped read-only (RAII); its pages are given back as a scan passes them.
class MappedFile {
 public:
  explicit MappedFile(const std::string& path) {
    fd_ = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
    if (fd_ < 0) throw std::runtime_error(path + ": cannot open: " + std::strerror(errno));
    struct stat st {};
    if (::fstat(fd_, &st) != 0 || !S_ISREG(st.st_mode)) {
      ::close(fd_);
      throw std::runtime_error(path + ": not a regular file");
    }
    size_ = std::size_t(st.st_size);
    if (size_ > 0) {
      void* p = ::mmap(nullptr, size_, PROT_READ, MAP_PRIVATE, fd_, 0);
      if (p == MAP_FAILED) {
        ::close(fd_);
        throw std::runtime_error(path + ": cannot map: " + std::strerror(errno));
      }
      data_ = static_cast<const char*>(p);
      (void)::madvise(const_cast<char*>(data_), size_, MADV_SEQUENTIAL);
    }
  }
  ~MappedFile() {
    if (data_) ::munmap(const_cast<char*>(data_), size_);
    if (fd_ >= 0) ::close(fd_);
  }
  MappedFile(const MappedFile&) = delete;
  MappedFile& operator=(const MappedFile&) = delete;
  [[nodiscard]] std::string_view bytes() const noexcept { return {data_ ? data_ : "", size_}; }
  /// The pages wholly before `offset` leave this process's memory (they stay in the page
  /// cache and come back if read again).
  void release_before(std::size_t offset) {
    static const std::size_t page = std::size_t(::sysconf(_SC_PAGESIZE));
    const std::size_t end = offset / page * page;
    if (end > released_) {
      (void)::madvise(const_cast<char*>(data_) + released_, end - released_, MADV_DONTNEED);
      released_ = end;
    }
  }

 private:
  int fd_ = -1;
  const char* data_ = nullptr;
  std::size_t size_ = 0, released_ = 0;
};

}  // namespace

RecordingWriter::RecordingWriter(const std::string& path) : path_(path) {
  fd_ = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd_ < 0) throw std::runtime_error(path + ": cannot create: " + std::strerror(errno));
  if (::write(fd_, kRecordingMagic, sizeof kRecordingMagic) != sizeof kRecordingMagic) {
    ::close(fd_);
    throw std::runtime_error(path + ": cannot write: " + std::strerror(errno));
  }
}

RecordingWriter::~RecordingWriter() {
  if (fd_ >= 0) ::close(fd_);
}

RecordingWriter::RecordingWriter(RecordingWriter&& o) noexcept
    : fd_(std::exchange(o.fd_, -1)),
      path_(std::move(o.path_)),
      pending_(std::move(o.pending_)),
      records_(o.records_),
      pending_records_(o.pending_records_),
      bytes_(o.bytes_) {}

void RecordingWriter::add(std::uint64_t t, std::string_view envelope) {
  // RecordEntry by hand: field 1 (varint) receive_time_ns, field 2 (bytes) the envelope as is
  std::string& head = head_;  // reused: no allocation in steady state
  head.clear();
  head.push_back(0x08);
  append_varint(head, t);
  head.push_back(0x12);
  append_varint(head, envelope.size());
  const auto n = static_cast<std::uint32_t>(head.size() + envelope.size());
  const std::size_t at = pending_.size();
  pending_.append(kRecordMarker, sizeof kRecordMarker);
  put_u32(pending_, n);
  const std::string_view length_bytes = std::string_view(pending_).substr(at + 4, 4);
  const std::uint32_t crc = crc32c(envelope, crc32c(head, crc32c(length_bytes)));
  put_u32(pending_, crc);
  pending_ += head;
  pending_.append(envelope.data(), envelope.size());
  ++records_;
  ++pending_records_;
}

void RecordingWriter::flush() {
  std::size_t done = 0;
  while (done < pending_.size()) {
    const ssize_t n = ::write(fd_, pending_.data() + done, pending_.size() - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      const int e = errno;
      // Take back what this flush wrote: a record cut in part would be a damaged range in
      // the middle of the file once writing works again. Shrinking needs no space.
      if (done > 0 && (::ftruncate(fd_, off_t(bytes_)) != 0 ||
                       ::lseek(fd_, off_t(bytes_), SEEK_SET) != off_t(bytes_))) {
        bytes_ += done;  // cannot: the torn record stays, and the reader skips it
        pending_.erase(0, done);
      }
      throw std::runtime_error(path_ + ": write failed: " + std::strerror(e));
    }
    done += std::size_t(n);
  }
  bytes_ += done;
  pending_.clear();
  pending_records_ = 0;
}

std::pair<std::uint64_t, std::uint64_t> RecordingWriter::discard() noexcept {
  const std::pair<std::uint64_t, std::uint64_t> lost{pending_records_, pending_.size()};
  records_ -= pending_records_;
  pending_records_ = 0;
  pending_.clear();
  return lost;
}

void RecordingWriter::sync() {
  if (fd_ >= 0) ::fsync(fd_);
}

std::vector<std::string> RecordingScan::problems(const std::string& name) const {
  std::vector<std::string> out;
  std::uint64_t skipped = 0;
  for (const auto& r : damaged) {
    skipped += r.end - r.begin;
    out.push_back(name + ": bytes " + std::to_string(r.begin) + ".." + std::to_string(r.end) +
                  " damaged (" + std::to_string(r.end - r.begin) + " bytes, after record " +
                  std::to_string(r.records_before) + "): " + r.what +
                  (r.end < file_bytes ? "; resumed at the next whole record"
                                      : "; nothing readable after it"));
  }
  if (!damaged.empty())
    out.push_back(name + ": " + std::to_string(damaged.size()) + " damaged range(s), " +
                  std::to_string(skipped) + " bytes skipped; " + std::to_string(records_read) +
                  " whole records read");
  return out;
}

Recording parse_recording(std::string_view d, const std::string& name) {
  Recording rec;
  scan(d, name, rec, [&](std::size_t, std::uint32_t, wire::RecordEntry& e) {
    rec.entries.push_back(std::move(e));
  });
  return rec;
}

Recording read_recording(const std::string& path) {
  const MappedFile f(path);
  return parse_recording(f.bytes(), path);
}

RecordingIndex index_recording(const std::string& path) {
  MappedFile f(path);
  RecordingIndex index;
  scan(f.bytes(), path, index, [&](std::size_t at, std::uint32_t len, wire::RecordEntry& e) {
    index.records.push_back({at, len, e.receive_time_ns(), e.envelope().has_frame()});
    if (at > (std::size_t(8) << 20)) f.release_before(at - (std::size_t(8) << 20));
  });
  return index;
}

RecordReader::RecordReader(const std::string& path) : path_(path) {
  fd_ = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd_ < 0) throw std::runtime_error(path + ": cannot open: " + std::strerror(errno));
}

RecordReader::~RecordReader() {
  if (fd_ >= 0) ::close(fd_);
}

void RecordReader::read(const RecordPlace& r, wire::RecordEntry& out) {
  buf_.resize(r.bytes);
  std::size_t done = 0;
  while (done < r.bytes) {
    const ssize_t n = ::pread(fd_, buf_.data() + done, r.bytes - done, off_t(r.offset + done));
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0)
      throw std::runtime_error(path_ + ": byte " + std::to_string(r.offset) +
                               ": cannot read the record again (" +
                               (n < 0 ? std::strerror(errno) : "the file shrank") + ")");
    done += std::size_t(n);
  }
  if (!out.ParseFromArray(buf_.data(), int(buf_.size())))
    throw std::runtime_error(path_ + ": byte " + std::to_string(r.offset) +
                             ": the record changed since it was read (the file is being "
                             "written?)");
}

}  // namespace kinespec::stream
