#pragma once
/// An error-state Kalman filter on SE(3) with a constant-velocity model, for one tool.
///
/// Nominal state: position p (mm) and velocity v (mm/s) in the reference frame, orientation
/// R = R_ref_tool and angular velocity w (rad/s, reference frame). Error state (12-D):
/// dp, dv, dtheta, dw with R_true = exp(dtheta) R. Motion: p' = p + v dt, R' = exp(w dt) R,
/// with white acceleration (spectral density q_p, mm^2/s^3 per axis) and white angular
/// acceleration (q_r, rad^2/s^3 per axis). A measurement is a whole pose with isotropic
/// noise: per-axis sigma_p (mm) and sigma_r (rad).
///
/// Because the motion model, the process noise and the measurement noise are the same on
/// every axis, the 12x12 covariance is block diagonal with one 2x2 block [d, dot] repeated on
/// the three position axes and one on the three rotation axes (to first order in w dt). The
/// filter keeps just those two 2x2 blocks: exact for this model, allocation-free and a few
/// dozen flops per step.
///
/// A measurement older than the filter's time by lag L (out of sequence: the optical
/// tracker's latency is larger than the EM tracker's) is applied by retrodiction: it
/// observes p - v L (and exp(-w L) R), H = [1, -L], with the process noise of L added to its
/// variance. No allocation, no rewind.

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/core/pose.hpp"

namespace hybridtrack::fusion {

/// Settings of `PoseFilter`.
struct PoseFilterOptions {
  double accel_psd_mm2_s3 = 1.0e4;  ///< q_p: white acceleration, per axis (mm^2/s^3)
  double angular_accel_psd_rad2_s3 = 2.0;  ///< q_r: white angular acceleration, per axis (rad^2/s^3)
  double initial_velocity_sigma_mm_s = 300.0;  ///< per axis, at the first measurement (mm/s)
  double initial_angular_velocity_sigma_rad_s = 3.0;  ///< per axis (rad/s)
  double max_lag_s = 0.1;  ///< an older measurement is not applied (s)
};

/// Checks the options (every field finite and > 0); the message names the field.
[[nodiscard]] Result<void> validate(const PoseFilterOptions& options);

/// The filter's whole state: small, copyable.
struct PoseFilterState {
  bool initialised = false;
  double t_s = 0.0;  ///< time of the estimate (aligned host clock, s)
  Eigen::Vector3d p_mm = Eigen::Vector3d::Zero();
  Eigen::Vector3d v_mm_s = Eigen::Vector3d::Zero();
  Eigen::Quaterniond q = Eigen::Quaterniond::Identity();  ///< R_ref_tool
  Eigen::Vector3d w_rad_s = Eigen::Vector3d::Zero();
  Eigen::Matrix2d P_position = Eigen::Matrix2d::Zero();  ///< per-axis covariance of (p, v): mm^2, mm^2/s, mm^2/s^2
  Eigen::Matrix2d P_rotation = Eigen::Matrix2d::Zero();  ///< per-axis covariance of (theta, w): rad^2 ...
};

/// What one update did.
struct FilterUpdate {
  bool applied = false;  ///< false: too old (beyond max_lag_s) or not finite
  /// Normalised innovation squared (chi^2 with 6 degrees of freedom for a consistent filter).
  double nis = 0.0;
  double innovation_mm = 0.0;   ///< |position innovation| (mm)
  double innovation_rad = 0.0;  ///< |rotation innovation| (rad)
};

/// Constant-velocity error-state Kalman filter on SE(3) (see the file comment).
class PoseFilter {
 public:
  explicit PoseFilter(const PoseFilterOptions& options = {}) : options_(options) {}

  /// Forgets everything (the next measurement initialises).
  void reset() { state_ = PoseFilterState{}; }
  [[nodiscard]] bool initialised() const { return state_.initialised; }
  [[nodiscard]] const PoseFilterState& state() const { return state_; }

  /// Moves the estimate to `t_s` (no-op when `t_s` is not later than the filter's time).
  void predict(double t_s);

  /// The innovation test of a measurement without applying it (see `update`).
  [[nodiscard]] FilterUpdate test(double t_s, const Pose& T_ref_tool, double sigma_mm, double sigma_rad) const;

  /// Fuses a pose measured at `t_s` with per-axis noise sigma_mm (mm) and sigma_rad (rad):
  /// initialises on the first one; predicts to a later `t_s`; retrodicts for an earlier
  /// one within max_lag_s.
  FilterUpdate update(double t_s, const Pose& T_ref_tool, double sigma_mm, double sigma_rad);

  /// Puts the pose at a measurement the filter disagreed with, keeping its velocities and
  /// their variances (the motion was not in question): p, R := the measurement, position
  /// and rotation variances := its sigmas^2, cross terms 0. Initialises when not initialised.
  void reanchor(double t_s, const Pose& T_ref_tool, double sigma_mm, double sigma_rad);

  /// The estimate moved to `t_s` (not changing the filter).
  [[nodiscard]] Pose pose_at(double t_s) const;
  /// Per-axis position standard deviation at `t_s` (mm; +inf before initialisation).
  [[nodiscard]] double position_sigma_mm(double t_s) const;
  /// Per-axis rotation standard deviation at `t_s` (rad; +inf before initialisation).
  [[nodiscard]] double rotation_sigma_rad(double t_s) const;

 private:
  struct Innovation {
    Eigen::Vector3d y_p, y_r;  ///< position (mm) and rotation vector (rad) innovations
    Eigen::Vector2d h;         ///< H = [1, -lag] per axis
    double s_p = 0.0, s_r = 0.0;  ///< per-axis innovation variances
  };
  [[nodiscard]] Innovation innovation(double t_s, const Pose& T_ref_tool, double sigma_mm, double sigma_rad) const;

  PoseFilterOptions options_;
  PoseFilterState state_;
};

}  // namespace hybridtrack::fusion
