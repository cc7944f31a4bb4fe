#pragma once
/// \file settings.hpp
/// The live pipeline's settings, in one home: the fields and their defaults, what each is
/// (for_each_field), their check, equality, what a model trained with other settings is told
/// (differences), and their JSON and wire forms. The command line (tools/live_options.cpp), the
/// model file (learn/model.cpp), every update (the wire) and the node read them from here.
/// Defaults and their reasons: docs/pipeline.md. Value type, any thread.

#include <cstddef>
#include <nlohmann/json_fwd.hpp>
#include <string>

#include "dsp/filter_design.hpp"
#include "dsp/spectrum.hpp"
#include "kinespec.pb.h"

namespace kinespec::stream {

struct PipelineSettings {
  dsp::FilterKind filter = dsp::FilterKind::butterworth;
  int order = 4;
  double cutoff_hz = 6.0;
  double ripple_db = 0.5;
  double window_s = 2.0;                  ///< sliding window of speeds
  unsigned hop_frames = 1;                ///< a feature update every hop frames
  dsp::FeatureWeights weights{1.0, 1.0};  ///< k1, k2
  double max_bridge_s = 0.1;  ///< gaps up to this long are interpolated, longer ones restart
  double min_fill = 0.5;      ///< below this window fill an update carries no label

  /// Throws std::invalid_argument naming the parameter if out of range (for any rate).
  void validate() const;
  /// The window length in speed samples at `rate_hz` (at least 2).
  [[nodiscard]] std::size_t window_frames(double rate_hz) const;
  friend bool operator==(const PipelineSettings&, const PipelineSettings&) = default;
};

/// Calls f(name, value, bound) for each field, in the order above: `name` the field's name in
/// JSON and on the wire, `value` a reference to it (dsp::FilterKind, int, unsigned or double),
/// `bound` whether a model trained with a value must be used with the same one (what shapes a
/// window's features, its embedding and when it is labelled) or may be the node's own (how
/// often updates come: hop_frames; what a gap is: max_bridge_s). The one list every form below
/// is written from. (ripple_db binds only a Chebyshev I filter: differences() says so.)
template <class S, class F>
void for_each_field(S& s, F&& f) {
  f("filter", s.filter, true);
  f("order", s.order, true);
  f("cutoff_hz", s.cutoff_hz, true);
  f("ripple_db", s.ripple_db, true);
  f("window_s", s.window_s, true);
  f("hop_frames", s.hop_frames, false);
  f("k1", s.weights.k1, true);
  f("k2", s.weights.k2, true);
  f("max_bridge_s", s.max_bridge_s, false);
  f("min_fill", s.min_fill, true);
}

/// Why settings `theirs` (a model's) cannot be used where `mine` are (the node's): each bound
/// field that differs, "window_s is 2 here but 1.5 in the model", joined by "; "; "" if none.
[[nodiscard]] std::string differences(const PipelineSettings& mine, const PipelineSettings& theirs);

/// JSON: an object with one member per field (for_each_field's names; the filter by name). The
/// reader takes max_bridge_s, which files before 0.2.0 lack, from the default, and throws
/// std::invalid_argument naming a member that is missing or not of its type, or a setting out
/// of range.
void to_json(nlohmann::json& j, const PipelineSettings& s);
[[nodiscard]] PipelineSettings settings_from_json(const nlohmann::json& j);

/// The wire form every update carries (proto/kinespec.proto PipelineSettings).
[[nodiscard]] wire::PipelineSettings to_wire(const PipelineSettings& s);

}  // namespace kinespec::stream
