#pragma once
/// \file model.hpp
/// The motion-category model: category centroids (and spreads) in the (q1, qc) plane, the
/// pipeline settings they were trained with, and the labelling rule. Stored as JSON (format
/// "kinespec-model/1"; README, section "The model file").
///
/// Labelling a feature point p of a window:
///   - ""        the window is less than min_fill full (warming up);
///   - "still"   the window's mean speed is below still_speed (body heights per second), or the
///               spectrum is zero (q1 = -inf): nobody moves, whatever the nearest centroid;
///   - "unknown" the nearest centroid is farther than unknown_factor x that category's spread
///               (its RMS distance of training points), with the spread taken as at least
///               min_spread: p is unlike anything the model saw;
///   - else the nearest category's name.

#include <optional>
#include <string>
#include <vector>

#include "dsp/cluster.hpp"
#include "performer.hpp"

namespace kinespec::stream {

struct Model {
  PipelineSettings settings;
  std::vector<dsp::Category> categories;
  double unknown_factor = 3.0;
  double still_speed = 0.05;
  double min_spread = 0.05;
  std::vector<std::string> clips;  ///< "category/file" of every training clip
  std::string trained_with;        ///< the command line that made it

  /// Throws std::runtime_error "FILE: ..." on unreadable JSON, a missing field, a wrong format
  /// tag or invalid values.
  static Model load(const std::string& path);
  void save(const std::string& path) const;

  /// Empty if `s` produces the same features as the model's settings (filter, order, cut-off,
  /// ripple for Chebyshev, window, k1, k2); else a sentence naming each difference.
  [[nodiscard]] std::string mismatch(const PipelineSettings& s) const;

  [[nodiscard]] dsp::NearestCentroid classifier() const { return dsp::NearestCentroid(categories); }
};

struct Label {
  std::string name;  ///< see the file comment
  int nearest = -1;  ///< index into categories, -1 if none
};

/// The labelling rule (see file comment). `distances` are filled with the distance to every
/// category (no allocation once sized).
[[nodiscard]] const std::string& label_point(const Model& m, const dsp::NearestCentroid& nc,
                                             const PipelineOutput& out, double min_fill,
                                             std::vector<double>& distances,
                                             int* nearest = nullptr);

}  // namespace kinespec::stream
