#pragma once
/// Hand-eye / robot-world calibration AX = YB for an EM sensor rigidly fixed to an optical
/// marker, both tracked at N static poses:
///   A_i = T_opt_marker,i (optical tracker), B_i = T_em_sensor,i (EM tracker),
///   X = T_marker_sensor (sensor in the marker frame), Y = T_opt_em (EM frame in the optical frame),
///   A_i X = Y B_i  for every pose i.
/// Closed form after Shah (2013), "Solving the robot-world/hand-eye calibration problem using the
/// Kronecker product" (also Li, Wang & Wu 2010): the rotations span the null space of the stacked
/// Kronecker system [I (x) R_A,i   -(R_B,i^T (x) I)] [vec R_X; vec R_Y] = 0 (SVD / eigen), projected onto
/// SO(3) with det +1; the translations then follow by linear least squares from
/// R_A,i t_X - t_Y = R_Y t_B,i - t_A,i. A Levenberg-Marquardt refinement over the 12 parameters
/// (rotation increments as rotation vectors) then minimises position residuals at four points of the
/// sensor frame. Translations are mm, angles as named.

#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/core/pose.hpp"

namespace hybridtrack::registration {

/// Options of `solve_hand_eye`.
struct HandEyeOptions {
  /// Refine the closed form by Levenberg-Marquardt. The cost is sum_i sum_p |A_i X p - Y B_i p|^2 over
  /// the sensor-frame points p = 0, L e_x, L e_y, L e_z with L = `lever_mm`: a position residual at the
  /// sensor origin plus rotation residuals weighted by L mm per rad. Off: the closed form as it is.
  bool refine = true;
  /// Lever L (mm) of the refinement points, i.e. the weight of rotation against translation (mm/rad).
  double lever_mm = 100.0;
  /// Refinement stops when a step moves no point by more than this (mm, rotations times `lever_mm`),
  /// when no step lowers the cost any more, or after `max_iterations` (then `converged` is false).
  double step_tolerance_mm = 1e-9;
  int max_iterations = 100;
  /// Reject outlier rows: least median of squares over 3-pose subsets (closed form on each), then a
  /// chi-3 cut (`cutoff_sigma` times the robust per-axis sigma) on both the position residual at the
  /// sensor origin and the rotation residual, refitting on the inliers until the set is stable.
  /// Off: every row is used.
  bool robust = true;
  std::size_t max_trials = 300;              ///< robust mode: 3-pose subsets tried
  std::uint64_t seed = 1;                    ///< robust mode: seed of the subset sampler (std::mt19937_64)
  double cutoff_sigma = 4.0331;              ///< robust mode: cut in per-axis sigmas (chi-3 99.9 % quantile)
  double min_position_threshold_mm = 1e-6;   ///< robust mode: floor of the position cut (mm)
  double min_rotation_threshold_deg = 1e-6;  ///< robust mode: floor of the rotation cut (deg)
  /// Usability limits (the report is judged against them, see `HandEyeReport::degeneracy`).
  double min_rotation_spread_deg = 5.0;  ///< largest angle of an A_i from their mean, at least
  double min_axis_spread_deg = 2.0;      ///< RMS rotation off the main rotation axis, at least
  double max_condition = 100.0;          ///< of the rotation system, at most
  double max_position_rms_mm = 5.0;      ///< RMS position residual over the inliers, at most
};

/// The result of `solve_hand_eye`. Check `usable()` before using it. Summary statistics are over the
/// rows kept (all rows in plain mode); the per-row vectors cover every row.
struct [[nodiscard]] HandEyeReport {
  Pose T_marker_sensor;                        ///< X: maps sensor-frame points into the optical-marker frame (mm)
  Pose T_opt_em;                               ///< Y: maps EM-frame points into the optical-tracker frame (mm)
  std::vector<double> position_residuals_mm;   ///< per row: |A_i X 0 - Y B_i 0| at the sensor origin (mm)
  double position_residual_median_mm = 0.0;    ///< median over the kept rows (mm)
  double position_residual_max_mm = 0.0;       ///< largest over the kept rows (mm)
  double position_residual_rms_mm = 0.0;       ///< RMS over the kept rows (mm)
  std::vector<double> rotation_residuals_deg;  ///< per row: angle of (A_i X)^-1 (Y B_i) (deg)
  std::vector<std::size_t> rejected;           ///< rows taken as outliers (robust mode), ascending
  std::size_t pose_count = 0;                  ///< rows given
  double rotation_spread_deg = 0.0;            ///< largest angle of a kept A_i rotation from their chordal mean
  double rotation_axis_spread_deg = 0.0;       ///< RMS of the kept A_i rotation vectors (about the mean) off their
                                               ///< main axis: near 0 when all rotations share one axis
  /// Of the kept rows' rotation system: largest over second-smallest singular value of the stacked
  /// Kronecker matrix (the smallest is ~0). Large when the null space, i.e. (R_X, R_Y), is not unique.
  double condition = 0.0;
  int iterations = 0;     ///< Levenberg-Marquardt iterations of the final refinement (0 when off)
  bool converged = true;  ///< refinement met its stopping rule before `max_iterations`
  /// The limits this report was judged against (copied from the options).
  double min_rotation_spread_deg = 5.0;
  double min_axis_spread_deg = 2.0;
  double max_condition = 100.0;
  double max_position_rms_mm = 5.0;

  /// Says why the report is not usable, with the numbers ("too little rotation: ..."), empty when usable.
  [[nodiscard]] std::string degeneracy() const;
  /// Enough rotation about more than one axis, well conditioned, residual RMS within its limit, at least
  /// half the rows kept, refinement converged, everything finite.
  [[nodiscard]] bool usable() const;
};

/// Solves A_i X = Y B_i for X = T_marker_sensor and Y = T_opt_em from paired static poses
/// `T_opt_marker` (A_i) and `T_em_sensor` (B_i), mm. Fails with an `Error` on mismatched counts
/// (InvalidArgument), fewer than 3 poses, rotations that leave the null space exactly non-unique (no
/// rotation, or rotation about one axis, noise-free), or, in robust mode, no usable 3-pose subset or
/// fewer than 3 inliers (Degenerate). Poorly determined but solvable sets give a report whose `usable()`
/// is false and whose `degeneracy()` says why.
[[nodiscard]] Result<HandEyeReport> solve_hand_eye(std::span<const Pose> T_opt_marker,
                                                   std::span<const Pose> T_em_sensor,
                                                   const HandEyeOptions& options = {});

}  // namespace hybridtrack::registration
