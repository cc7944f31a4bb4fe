#pragma once
/// \file osc.hpp
/// OSC out for creative tools (TouchDesigner, Max/MSP, Isadora, Unity), over UDP with liblo.
/// Per feature update one bundle (timetag "immediately") of two messages:
///   /kinespec/<stream_id>/features  f q1, f qc, f window_fill   (q1 = qc = -inf: no motion)
///   /kinespec/<stream_id>/label     s label, f confidence, s runner_up
/// and when a stream closes:
///   /kinespec/<stream_id>/ended     s reason
/// Stream ids are [A-Za-z0-9_.:-] (proto/kinespec.proto), so every address is valid OSC.

#include <chrono>
#include <cstdint>
#include <memory>
#include <string>
#include <unordered_map>

#include "kinespec.pb.h"

namespace kinespec::room {

/// One OSC destination. Move-only RAII owner of the liblo address. One thread.
class OscOut {
 public:
  /// `host_port` HOST:PORT; `max_hz` thins each stream to at most that many bundles a second
  /// (0: every update). Throws std::invalid_argument on a malformed HOST:PORT or max_hz < 0.
  OscOut(const std::string& host_port, double max_hz);
  ~OscOut();
  OscOut(OscOut&&) noexcept;
  OscOut& operator=(OscOut&&) = delete;
  OscOut(const OscOut&) = delete;
  OscOut& operator=(const OscOut&) = delete;

  /// Sends the update's bundle if its stream's next is due (one every 1 / max_hz on average,
  /// never more than a quarter period early; 'ended' always goes out). Returns false if the
  /// datagram could not be sent (counted in errors()).
  bool send(const wire::FeatureUpdate& u, std::chrono::steady_clock::time_point now);
  [[nodiscard]] std::uint64_t sent() const noexcept { return sent_; }
  [[nodiscard]] std::uint64_t errors() const noexcept { return errors_; }
  [[nodiscard]] const std::string& destination() const noexcept { return where_; }

 private:
  void* address_ = nullptr;  // lo_address (liblo stays out of the header)
  std::string where_;
  std::chrono::steady_clock::duration min_gap_{};
  std::unordered_map<std::string, std::chrono::steady_clock::time_point> last_;  // next due
  std::uint64_t sent_ = 0, errors_ = 0;
};

}  // namespace kinespec::room
