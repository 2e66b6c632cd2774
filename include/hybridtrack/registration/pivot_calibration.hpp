#pragma once
/// Pivot calibration: a tracked tool is rotated about its tip resting in a fixed divot.
/// For every pose T_tracker_tool_i = (R_i, t_i), R_i p_tip_in_tool + t_i = p_pivot_in_tracker;
/// stacking the poses gives [R_i  -I] [p_tip; p_pivot] = -t_i, solved by linear least
/// squares (the algebraic two-step-free method, e.g. Yaniv 2015).

#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/core/pose.hpp"

namespace hybridtrack::registration {

/// Options of `calibrate_pivot`.
struct PivotOptions {
  /// Reject outlier poses (least median of squares over 3-pose subsets, then refits on
  /// the inliers). Off: plain least squares over all poses.
  bool robust = true;
  /// Condition number of the stacked system above which the rotation is too little to
  /// determine the tip (the report is then not usable). Tip error grows with it.
  double max_condition = 50.0;
  /// Largest acceptable RMS of the 3-D tip residual over the poses kept (mm). Above it the
  /// tip did not stay in the divot (or the data is not a pivot), and the report is not usable.
  double max_rms_mm = 5.0;
  /// Robust mode: minimal subsets tried, sampler seed, outlier cut (sigma), fixed
  /// threshold (mm, 0 = derived) and its floor (mm).
  std::size_t max_trials = 500;
  std::uint64_t seed = 1;
  double cutoff_sigma = 4.0331;
  double inlier_threshold_mm = 0.0;
  double min_threshold_mm = 1e-6;
};

/// The result of a pivot calibration. Check `usable()` before using it.
struct [[nodiscard]] PivotReport {
  Eigen::Vector3d p_tip_in_tool = Eigen::Vector3d::Zero();        ///< tip offset, tool frame (mm)
  Eigen::Vector3d p_pivot_in_tracker = Eigen::Vector3d::Zero();   ///< pivot point, tracker frame (mm)
  double rms_mm = 0.0;   ///< RMS of the 3-D tip residual |R_i p_tip + t_i - p_pivot| over the inliers
  double max_mm = 0.0;   ///< largest 3-D tip residual over the inliers
  std::vector<double> residuals_mm;   ///< 3-D tip residual of every pose
  std::vector<std::size_t> rejected;  ///< poses taken as outliers (robust mode), ascending
  std::size_t pose_count = 0;         ///< poses given
  double condition_number = 0.0;      ///< of the stacked least-squares system of the inliers
  double rotation_spread_deg = 0.0;   ///< largest angle of an inlier pose from their mean rotation
  /// 1-sigma uncertainty of the tip offset per axis (mm), from the residuals and the
  /// normal matrix: sigma^2 (A^T A)^-1.
  Eigen::Vector3d tip_sd_mm = Eigen::Vector3d::Zero();
  double max_condition = 50.0;        ///< the conditioning limit this report was judged against
  double max_rms_mm = 5.0;            ///< the residual limit this report was judged against (mm)

  /// Says why the report is not usable ("too little rotation: ..."), empty when it is.
  [[nodiscard]] std::string degeneracy() const;
  /// Finite, well conditioned, residual RMS within its limit, and at least half the poses kept.
  [[nodiscard]] bool usable() const;
};

/// Calibrates the tip offset and pivot point from tool poses T_tracker_tool (mm). Fails
/// with an `Error` on fewer than 3 poses, on rotation so little that the system is
/// singular, or when no non-degenerate 3-pose subset exists in robust mode; a poorly
/// conditioned but solvable set gives a report whose `usable()` is false.
[[nodiscard]] Result<PivotReport> calibrate_pivot(std::span<const Pose> T_tracker_tool,
                                                  const PivotOptions& options = {});

}  // namespace hybridtrack::registration
