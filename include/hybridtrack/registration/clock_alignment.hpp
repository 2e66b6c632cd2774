#pragma once
/// Clock alignment of two devices that share no clock (e.g. an Aurora and a Polaris file
/// recorded side by side, each started by hand): the offset between their clocks, which may
/// be tens of seconds, from the motion of one physical point both followed. A coarse search
/// over a wide range cross-correlates the point's speed on a coarse grid (the idea of
/// `estimate_time_offset`, which is frame-independent: no registration needed first); the
/// coarse peak is then refined by `estimate_time_offset` in a narrow window around it.

#include <Eigen/Core>
#include <cstddef>
#include <limits>
#include <span>
#include <string>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/registration/temporal_calibration.hpp"

namespace hybridtrack::registration {

/// Settings of `align_clocks` (s, mm/s).
struct ClockAlignmentOptions {
  double max_offset_s = 60.0;   ///< coarse search over offsets in [-max_offset_s, max_offset_s], > 0
  double coarse_step_s = 0.05;  ///< coarse grid step, > 0 and <= max_offset_s / 4
  /// Speed window of the coarse search (s), > 0: wider than the fine one, so the coarse
  /// correlation is smooth enough for its peak to be found on the coarse grid.
  double coarse_speed_window_s = 0.5;
  double max_gap_s = 0.2;  ///< a series is not interpolated across a larger gap (coarse search), > 0
  /// At each coarse offset, at least this fraction of the shorter series' span must overlap
  /// the other series, in (0, 1]; fewer overlapping points make a noisy correlation.
  double min_overlap_fraction = 0.5;
  /// A second coarse peak (outside the first one's lobe, where the correlation stays above
  /// half the peak) at least this fraction of the first makes the offset ambiguous, in (0, 1].
  double max_second_peak_ratio = 0.9;
  /// The refinement around the coarse peak; its max_lag_s (default 0.25 s here) must
  /// exceed coarse_step_s. Its min_speed_sd_mm_s and min_correlation are also the limits
  /// of the coarse search.
  TemporalCalibrationOptions refine = {.max_lag_s = 0.25};
  /// Disjoint segments of the overlap refined on their own for the uncertainty, >= 3 (each
  /// must be at least 4 refine.max_lag_s long).
  std::size_t segments = 5;
};

/// The clock offset and how much to trust it.
struct ClockAlignmentReport {
  /// moving(t + offset_s) matches reference(t): subtract offset_s from the moving device's
  /// times to put them on the reference device's clock (s). Coarse peak + refinement.
  double offset_s = 0.0;
  /// Standard uncertainty of offset_s (s), from the spread of estimates on disjoint
  /// segments (not from the width of the correlation peak): the sample standard deviation of
  /// the offsets refined on `segments` disjoint parts of the overlap, divided by the square
  /// root of the number of parts that gave a usable estimate (the standard error of their
  /// mean, assuming the parts' errors independent). An error common to all parts is not in
  /// it: the refinement grid's interpolation bias (well under refine.step_s) and any
  /// difference of the two devices' latencies. +Inf when fewer than 3 parts gave one.
  double uncertainty_s = std::numeric_limits<double>::infinity();
  double segment_spread_s = std::numeric_limits<double>::infinity();  ///< that standard deviation (s)
  std::size_t segments_used = 0;                                      ///< segments that gave a usable estimate
  double correlation = 0.0;         ///< normalised speed cross-correlation at the refined peak, in [-1, 1]
  double coarse_offset_s = 0.0;     ///< the coarse peak (s)
  double coarse_correlation = 0.0;  ///< the correlation there
  /// The highest local maximum of the coarse correlation outside the first peak's lobe (0
  /// when there is none) and where it is (s).
  double second_peak_correlation = 0.0;
  double second_peak_offset_s = 0.0;
  double reference_speed_sd_mm_s = 0.0;  ///< speed standard deviation on the coarse grid
  double moving_speed_sd_mm_s = 0.0;
  bool at_search_edge = false;  ///< the coarse peak lies at +-max_offset_s: the true offset may be beyond
  /// Why the refinement is not usable (its `degeneracy()`); empty when it is or was not run.
  std::string refine_degeneracy;
  bool refined = false;            ///< the refinement ran (not when the coarse search found no peak)
  double min_speed_sd_mm_s = 0.0;  ///< the options' limits, for `usable()`
  double min_correlation = 0.0;
  double max_second_peak_ratio = 0.0;

  /// Enough motion, a peak inside the range and not ambiguous, a usable refinement with a
  /// strong correlation, and a finite uncertainty.
  [[nodiscard]] bool usable() const;
  /// Why it is not usable ("ambiguous: a second peak ..."); empty when usable.
  [[nodiscard]] std::string degeneracy() const;
};

/// Finds the offset between the clocks of two devices that followed the same physical
/// point. Each series is times (s, strictly increasing, in that device's own clock) and
/// positions (mm, in any frame). Fails (InvalidArgument) naming the option, or the series
/// and index, on bad options, unequal lengths, non-finite values or times that do not
/// increase; and when the refinement around the coarse peak fails (its message, e.g. an
/// overlap there shorter than 4 refine.max_lag_s). Too little motion, an ambiguous or weak
/// peak are not failures: the report says so (`usable()` false).
[[nodiscard]] Result<ClockAlignmentReport> align_clocks(std::span<const double> reference_t_s,
                                                        std::span<const Eigen::Vector3d> reference_p_mm,
                                                        std::span<const double> moving_t_s,
                                                        std::span<const Eigen::Vector3d> moving_p_mm,
                                                        const ClockAlignmentOptions& options = {});

}  // namespace hybridtrack::registration
