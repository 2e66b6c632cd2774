#pragma once
/// Temporal calibration: the time offset between two trackers that follow the same moving
/// point, found by cross-correlating the point's speed as each tracker saw it (the approach
/// of PLUS's temporal calibration). Speed is frame-independent, so neither registration nor
/// hand-eye calibration is needed first; the two series must follow the same physical point
/// (for a marker and a sensor on one tool: the optical pose mapped to the sensor's position).

#include <Eigen/Core>
#include <cstddef>
#include <span>
#include <string>

#include "hybridtrack/core/error.hpp"

namespace hybridtrack::registration {

/// Settings of `estimate_time_offset` (s, mm/s).
struct TemporalCalibrationOptions {
  double max_lag_s = 0.5;  ///< offsets searched in [-max_lag_s, max_lag_s], > 0
  double step_s = 0.002;   ///< resampling grid step, > 0 and <= max_lag_s
  /// speed = |p(t + w/2) - p(t - w/2)| / w, > 0. It smooths the jitter, which otherwise
  /// biases the peak: on or-case's stylus (EM 0.35 mm, optical 0.1 mm per axis) the offset
  /// comes out 2.3 ms off at w = 0.1 s and 1.2 ms off at 0.2 s.
  double speed_window_s = 0.2;
  double max_gap_s = 0.1;          ///< a series is not interpolated across a larger gap, > 0
  double min_speed_sd_mm_s = 5.0;  ///< less speed variation than this is too little motion to be usable
  double min_correlation = 0.8;    ///< a weaker peak correlation is not usable, in (0, 1]
};

/// The estimated offset and how much to trust it.
struct TemporalCalibrationReport {
  /// moving(t + lag_s) matches reference(t): subtract lag_s from the moving series' times to
  /// put them on the reference's clock (s). Sub-step by a parabola through the peak.
  double lag_s = 0.0;
  double correlation = 0.0;              ///< normalised cross-correlation at the peak, in [-1, 1]
  double reference_speed_sd_mm_s = 0.0;  ///< standard deviation of the reference speed
  double moving_speed_sd_mm_s = 0.0;     ///< of the moving speed
  std::size_t samples = 0;               ///< grid points compared at the peak
  bool at_search_edge = false;           ///< the peak lies at +-max_lag_s: the true offset may be beyond
  double min_speed_sd_mm_s = 0.0;        ///< the options' limits, for `usable()`
  double min_correlation = 0.0;

  /// Enough motion in both series, a strong peak, inside the search range.
  [[nodiscard]] bool usable() const;
  /// Why it is not usable ("too little motion: ..."); empty when usable.
  [[nodiscard]] std::string degeneracy() const;
};

/// Estimates the time offset of `moving` against `reference`. Each series is times (s,
/// strictly increasing) and positions (mm) of the same point, in any frame. Both are
/// resampled on one grid over their common time span (linear interpolation, not across
/// gaps longer than max_gap_s), turned into speeds, and the normalised cross-correlation
/// of the speeds is maximised over the lags. Fails (InvalidArgument) naming the option or
/// the series and index on bad options, unequal lengths, non-finite values or times that do
/// not increase, and when the common span is shorter than 4 max_lag_s.
[[nodiscard]] Result<TemporalCalibrationReport> estimate_time_offset(std::span<const double> reference_t_s,
                                                                     std::span<const Eigen::Vector3d> reference_p_mm,
                                                                     std::span<const double> moving_t_s,
                                                                     std::span<const Eigen::Vector3d> moving_p_mm,
                                                                     const TemporalCalibrationOptions& options = {});

}  // namespace hybridtrack::registration
