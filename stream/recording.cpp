#include "recording.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include "wire.hpp"

namespace kinespec::stream {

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
      bytes_(o.bytes_) {}

void RecordingWriter::add(std::uint64_t t, std::string_view envelope) {
  // RecordEntry by hand: field 1 (varint) receive_time_ns, field 2 (bytes) the envelope as is
  std::string& head = head_;  // reused: no allocation in steady state
  head.clear();
  head.push_back(0x08);
  append_varint(head, t);
  head.push_back(0x12);
  append_varint(head, envelope.size());
  append_varint(pending_, head.size() + envelope.size());
  pending_ += head;
  pending_.append(envelope.data(), envelope.size());
  ++records_;
}

void RecordingWriter::flush() {
  bytes_ += pending_.size();
  std::size_t done = 0;
  while (done < pending_.size()) {
    const ssize_t n = ::write(fd_, pending_.data() + done, pending_.size() - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      throw std::runtime_error(path_ + ": write failed: " + std::strerror(errno));
    }
    done += std::size_t(n);
  }
  pending_.clear();
}

void RecordingWriter::sync() {
  if (fd_ >= 0) ::fsync(fd_);
}

Recording read_recording(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error(path + ": cannot open");
  std::stringstream ss;
  ss << in.rdbuf();
  const std::string data = ss.str();
  if (data.size() < sizeof kRecordingMagic ||
      std::memcmp(data.data(), kRecordingMagic, sizeof kRecordingMagic) != 0)
    throw std::runtime_error(path + ": not a kinespec recording (no KSPECRC1 magic)");
  Recording rec;
  std::size_t pos = sizeof kRecordingMagic;
  while (pos < data.size()) {
    const std::size_t start = pos;
    std::uint64_t len = 0;
    int shift = 0;
    bool ok = false;
    while (pos < data.size() && shift < 64) {
      const auto b = static_cast<unsigned char>(data[pos++]);
      len |= std::uint64_t(b & 0x7f) << shift;
      shift += 7;
      if (!(b & 0x80)) {
        ok = true;
        break;
      }
    }
    auto problem = [&](const std::string& what) {
      rec.tail_problem = path + ": record " + std::to_string(rec.entries.size() + 1) + " at byte " +
                         std::to_string(start) + ": " + what + "; " +
                         std::to_string(rec.entries.size()) + " whole records before it were read";
    };
    if (!ok) {
      problem("torn length prefix");
      break;
    }
    if (len > data.size() - pos) {
      problem("torn record (" + std::to_string(len) + " bytes announced, " +
              std::to_string(data.size() - pos) + " left)");
      break;
    }
    wire::RecordEntry e;
    if (!e.ParseFromArray(data.data() + pos, static_cast<int>(len))) {
      problem("does not parse");
      break;
    }
    rec.entries.push_back(std::move(e));
    pos += len;
  }
  return rec;
}

}  // namespace kinespec::stream
