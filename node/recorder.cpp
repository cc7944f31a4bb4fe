#include "recorder.hpp"

#include "stream/log.hpp"

namespace kinespec::node {

using steady = std::chrono::steady_clock;
using stream::log;
using stream::LogLevel;

Recorder::Recorder(std::string path) : path_(std::move(path)), writer_(path_) {}

void Recorder::add(std::uint64_t receive_ns, std::string_view envelope) noexcept {
  if (failed_ && steady::now() < retry_) {  // not recorded: counted
    lost_records_.fetch_add(1, std::memory_order_relaxed);
    lost_bytes_.fetch_add(envelope.size(), std::memory_order_relaxed);
    return;
  }
  try {
    writer_.add(receive_ns, envelope);
  } catch (const std::exception&) {  // (std::bad_alloc: counted as not recorded)
    lost_records_.fetch_add(1, std::memory_order_relaxed);
    lost_bytes_.fetch_add(envelope.size(), std::memory_order_relaxed);
  }
}

void Recorder::flush() noexcept {
  const std::uint64_t before = writer_.records();
  try {
    writer_.flush();
    recorded_.store(writer_.records(), std::memory_order_relaxed);
    if (failed_ && writer_.records() > before) {
      failed_ = false;
      log(LogLevel::warn, "recording " + path_ + " resumed; not recorded: " +
                              std::to_string(lost_records_.load()) + " messages, " +
                              std::to_string(lost_bytes_.load()) + " bytes");
    }
  } catch (const std::exception& e) {
    // A full disk stops the recording, never the analysis: what could not be written is
    // counted, and writing is tried again every kRetry.
    const auto [records, bytes] = writer_.discard();
    lost_records_.fetch_add(records, std::memory_order_relaxed);
    lost_bytes_.fetch_add(bytes, std::memory_order_relaxed);
    retry_ = steady::now() + kRetry;
    error_ = e.what();
    if (!failed_)
      log(LogLevel::error, std::string("recording ") + e.what() +
                               "; the analysis goes on, the recording is tried again every " +
                               std::to_string(kRetry.count()) +
                               " s (what is not recorded meanwhile is counted)");
    failed_ = true;
  }
}

void Recorder::finish() noexcept {
  retry_ = steady::now();  // a last try
  flush();
  try {
    writer_.sync();
  } catch (const std::exception& e) {
    log(LogLevel::error, "recording " + path_ + ": " + e.what());
  }
}

stream::RecordingContent Recorder::status() const noexcept {
  return {path_,
          error_,
          failed_,
          writer_.records(),
          writer_.bytes_written(),
          lost_records_.load(std::memory_order_relaxed),
          lost_bytes_.load(std::memory_order_relaxed)};
}

}  // namespace kinespec::node
