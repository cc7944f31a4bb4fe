#pragma once
/// \file study.hpp
/// The study of METHOD.md section 6 and beyond it, on a folder of labelled clips: for every
/// filter family, cut-off and integer weight pair (k1, k2), the Davies-Bouldin index of the
/// clips' (q1, qc) points grouped by category and the leave-one-out nearest-centroid accuracy;
/// per family the best without weights, the best on the grid with bootstrap intervals, and a
/// real-valued search from it. `kinespec study` runs it (tools/cmd_study.cpp).
///
/// The stages, in order: read_clips -> compute_spectra -> evaluate_grid (the Grid: every filter
/// x cut-off x (k1, k2)) -> summarise (per family: best without weights, best on the grid,
/// bootstrap intervals) -> search_real_valued; then write_tables and write_report.

#include <Eigen/Dense>
#include <optional>
#include <string>
#include <vector>

#include "clip_set.hpp"
#include "dsp/bootstrap.hpp"
#include "dsp/offline_filter.hpp"
#include "mocap/feature_input.hpp"

namespace kinespec::learn {

inline constexpr int kBootstrapResamples = 1000;
inline constexpr double kIntervalLevel = 0.95;

struct StudySettings {
  std::string dir, outdir;
  std::vector<dsp::FilterFamily> families;
  dsp::FilterApplication iir_application = dsp::FilterApplication::zero_phase;
  std::vector<double> cutoffs;
  int kmax = 10;
  double search_max = 20;
  int order = 4;
  double ripple_db = 0.5;
  std::optional<double> resample_hz;
  mocap::PelvisOrientation pelvis = mocap::PelvisOrientation::root_joint;
  std::string profile_file;  ///< --profile ("": profile.txt beside the clips, or detection)
  int threads = 1;
  bool plots = true;

  /// The filter of one (family, cut-off) setting: IIR families as --application says, the
  /// others in the frequency domain.
  [[nodiscard]] dsp::OfflineFilterSpec filter(dsp::FilterFamily family, double cutoff) const {
    dsp::OfflineFilterSpec o;
    o.family = family;
    o.application =
        dsp::is_iir(family) ? iir_application : dsp::FilterApplication::frequency_domain;
    o.order = order;
    o.cutoff_hz = cutoff;
    o.ripple_db = ripple_db;
    return o;
  }
};

struct ClipData {
  LabelledClip meta;
  std::string skeleton, format;
  double rate_hz = 0, file_rate_hz = 0;
  std::size_t frames = 0;
  std::vector<double> channels;
  std::string skipped;  // reason, if not used
};

/// The clips found and the ones used, with their categories.
struct ClipTable {
  std::vector<ClipData> all;
  std::vector<std::size_t> used;        // indices into all
  std::vector<std::string> categories;  // in order of first use
  std::vector<int> labels;              // per used clip, index into categories
  [[nodiscard]] const ClipData& used_clip(std::size_t u) const { return all[used[u]]; }
};

struct Setting {
  dsp::FilterFamily family;
  double cutoff;
};

struct ClipFeatures {          // one clip at one setting
  std::vector<double> q1, qc;  // per integer k
  std::size_t frames_used = 0;
  std::string error;
};

struct GridPoint {
  double db = NAN, loo = NAN;
};

/// Every (family, cut-off) setting x integer weights (k1, k2): the clips' features and, per
/// point, DB and leave-one-out accuracy.
class Grid {
 public:
  Grid(const StudySettings& o, std::size_t clips) : nk_(std::size_t(o.kmax + 1)) {
    for (auto f : o.families)
      for (double c : o.cutoffs) settings_.push_back({f, c});
    features_.assign(settings_.size(), std::vector<ClipFeatures>(clips));
    points_.resize(settings_.size() * nk_ * nk_);
  }
  [[nodiscard]] std::size_t settings() const noexcept { return settings_.size(); }
  [[nodiscard]] std::size_t weights() const noexcept { return nk_; }  // k = 0..weights()-1
  [[nodiscard]] const Setting& setting(std::size_t si) const { return settings_[si]; }
  [[nodiscard]] ClipFeatures& features(std::size_t si, std::size_t u) { return features_[si][u]; }
  [[nodiscard]] const ClipFeatures& features(std::size_t si, std::size_t u) const {
    return features_[si][u];
  }
  [[nodiscard]] GridPoint& at(std::size_t si, std::size_t k1, std::size_t k2) {
    return points_[(si * nk_ + k1) * nk_ + k2];
  }
  [[nodiscard]] const GridPoint& at(std::size_t si, std::size_t k1, std::size_t k2) const {
    return points_[(si * nk_ + k1) * nk_ + k2];
  }
  /// The clips' (q1, qc) at a grid point, one row per used clip (NaN where a clip failed).
  [[nodiscard]] Eigen::MatrixXd clip_points(std::size_t si, std::size_t k1, std::size_t k2) const {
    const auto& fs = features_[si];
    Eigen::MatrixXd p(Eigen::Index(fs.size()), 2);
    for (std::size_t u = 0; u < fs.size(); ++u) {
      p(Eigen::Index(u), 0) = fs[u].q1.empty() ? NAN : fs[u].q1[k1];
      p(Eigen::Index(u), 1) = fs[u].qc.empty() ? NAN : fs[u].qc[k2];
    }
    return p;
  }
  /// Calls f(si, k1, k2) for every grid point of `family`, in order.
  template <class F>
  void for_each_point(dsp::FilterFamily family, F&& f) const {
    for (std::size_t si = 0; si < settings_.size(); ++si) {
      if (settings_[si].family != family) continue;
      for (std::size_t k1 = 0; k1 < nk_; ++k1)
        for (std::size_t k2 = 0; k2 < nk_; ++k2) f(si, k1, k2);
    }
  }

 private:
  std::size_t nk_;
  std::vector<Setting> settings_;
  std::vector<std::vector<ClipFeatures>> features_;  // [setting][used clip]
  std::vector<GridPoint> points_;
};

/// Per family: the best cut-off without weights, the best grid point, the real-valued search
/// from it, and bootstrap intervals over the clips.
struct Summary {
  dsp::FilterFamily family;
  std::string application;
  std::size_t unw_si = 0;  // best cut-off without weights
  GridPoint unw;
  std::size_t best_si = 0, best_k1 = 0, best_k2 = 0;
  GridPoint best;
  double opt_k1 = NAN, opt_k2 = NAN;
  GridPoint opt;
  int evaluations = 0;
  dsp::Interval unw_db_ci, unw_loo_ci, best_db_ci, best_loo_ci;
  dsp::Interval weight_gain_ci;  // DB without weights - DB at the best grid point, paired
};

/// A study's results: the clips, the grid and the per-family summary.
struct Study {
  ClipTable clips;
  Grid grid;
  std::vector<Summary> summary;
};

/// Runs every stage (progress on stderr). Throws std::runtime_error if fewer than 2 categories
/// have usable clips.
[[nodiscard]] Study run_study(const StudySettings& o);

/// OUTDIR/clips.csv, points.csv, grid.csv, summary.csv, optimized.csv (and OUTDIR/figures/).
void write_tables(const StudySettings& o, const Study& s);

/// OUTDIR/report.md: the method, the conclusion, the tables, the figures (or why they are not
/// drawn: `plot_error`), the clips used and skipped.
void write_report(const StudySettings& o, const Study& s, double took_s,
                  const std::string& plot_error);

/// A number as the study prints it ("nan" if not finite; `precision` significant digits).
[[nodiscard]] std::string study_number(double v, int precision = 6);

}  // namespace kinespec::learn
