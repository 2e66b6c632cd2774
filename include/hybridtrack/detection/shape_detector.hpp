#pragma once
/// Shape check: a rigid body with three or more EM sensors keeps its shape, so a rigid fit
/// of the known sensor layout to the readings leaves only noise. It generalises the paper's
/// pair distance (2.5, eq. 4) to all pairs at once, and catches a sensor pushed sideways,
/// which leaves the distance to its partner unchanged. Optionally the sensors' measured
/// orientations are compared with the fitted body's.

#include <cstddef>
#include <limits>
#include <memory>
#include <span>
#include <string_view>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/core/pose.hpp"
#include "hybridtrack/detection/body_snapshot.hpp"
#include "hybridtrack/detection/detector.hpp"
#include "hybridtrack/detection/noise_model.hpp"

namespace hybridtrack::detection {

/// Settings of `ShapeDetector`.
struct ShapeOptions {
  /// Fixed mode (`fixed` > 0): the RMS residual threshold (mm). Noise-model mode: the
  /// false-alarm rate of the whole test (position and orientation parts together).
  ThresholdPolicy threshold;
  /// Fixed mode only: the orientation threshold (deg, > 0) for each sensor's angle.
  double orientation_fixed_deg = 2.0;
  /// Compare measured orientations with the fit when the body has `q_body_sensor`.
  bool use_orientation = true;
  /// EM jitter per axis as a function of range: position (mm) and orientation (deg).
  NoiseModel noise;
};

/// Which part of the shape test fired on the last snapshot.
enum class ShapeAlarm {
  None,         ///< neither part fired (or not evaluated)
  Position,     ///< only the position residuals
  Orientation,  ///< only an orientation residual
  Both,         ///< both parts
};

/// Rigid-shape check over the n >= 3 valid sensors of a body.
///
/// Fit. The body layout p_i (`RigidBody::p_sensor_in_body_mm`) is registered onto the
/// readings x_i (snapshot frame) by weighted least squares, min sum_i w_i |x_i - R p_i - t|^2
/// with w_i = 1 / sigma_i^2, sigma_i = `NoiseModel::sigma_mm(range_i)`, in closed form
/// (Horn's unit quaternion from the 3x3 weighted covariance, its eigenvalue by Newton's method
/// on the characteristic polynomial, as in Theobald's QCP; the same answer as
/// `registration::register_points` with these weights, computed without allocating).
/// Residuals r_i = |x_i - R p_i - t| (mm).
///
/// Statistic: RMS = sqrt(sum_i r_i^2 / n) (mm), over the n valid sensors.
///
/// Position part, noise-model mode. For a distortion-free reading x_i = x_true_i + e_i,
/// e_i ~ N(0, sigma_i^2 I), the weighted fit's residual sum T = sum_i r_i^2 / sigma_i^2
/// follows chi^2 with 3n - 6 degrees of freedom (to first order in sigma / body size). The
/// part fires when T > q_pos = chi2_{1-alpha_s}(3n - 6). The reported threshold is the RMS at
/// which T would reach q_pos with the residuals scaled uniformly:
///   threshold = sqrt(q_pos / (n H)),  H = (sum_i r_i^2 / sigma_i^2) / (sum_i r_i^2),
/// so `statistic > threshold` exactly when T > q_pos. With equal sigmas this is
/// sqrt(q_pos mean(sigma_i^2) / n); that formula is also used when all r_i are 0.
/// Fixed mode: fires when RMS > `ThresholdPolicy::fixed`; threshold = that value.
///
/// Orientation part (when `use_orientation`, the body has `q_body_sensor` and a fitted sensor
/// has a finite orientation; k such sensors): sensor i's angle is that of
/// R_meas,i (R_fit R_body_sensor,i)^-1, in deg. Noise-model mode: the residual rotation vector
/// is e_i = n_i - w, with n_i ~ N(0, s_i^2 I) the reading's orientation noise,
/// s_i = `NoiseModel::orientation_sigma_deg(range_i)`, and w the fit's rotation error,
/// independent of n_i, with covariance C = (sum_j w_j (|a_j|^2 I - a_j a_j^T))^-1 (rad^2),
/// a_j = R_fit (p_j - weighted centroid). So e_i^T (s_i^2 I + C)^-1 e_i ~ chi^2(3), and sensor i
/// fires when it exceeds q_ori = chi2_{1-alpha_s}(3). Its reported threshold (deg) is the
/// radius of that ellipsoid along e_i, so angle_i > threshold_i exactly when it fires; when
/// C is negligible (large bodies, near ranges) this is s_i sqrt(q_ori). (C is not negligible
/// on a small stylus: sensors at (0,0,0), (80,0,0), (30,60,0) mm at 305 mm give 0.2-0.35 deg
/// per axis, 2-3.5 times the reading's 0.1 deg.) Fixed mode: fires when angle_i > `orientation_fixed_deg`.
///
/// Sidak split (noise-model mode): with m = 1 + k tests, each uses alpha_s = 1 - (1 - alpha)^(1/m).
/// The position part is independent of the orientation parts (to first order), so with k = 0
/// or uncorrelated orientation residuals the whole test fires with probability alpha; the
/// orientation residuals share w, and then the rate is <= alpha (Royen's Gaussian
/// correlation inequality: every acceptance region is a symmetric convex set of one Gaussian
/// vector).
///
/// Decision: `statistic` and `threshold` are the position part's (mm); `distorted` is true
/// when either part fires, so it can be true with statistic <= threshold when only the
/// orientation fired (see `last_alarm()`, `last_orientation_deg()`).
/// Not evaluated with fewer than 3 valid sensors (valid and finite position), when the valid
/// sensors' layout is collinear, or when the snapshot's sensor count differs from the
/// body's. A valid reading whose `range_mm` is missing gets the noise model's floor.
class ShapeDetector final : public Detector {
 public:
  /// Validates the body (>= 3 sensors, one finite position per sensor name, a non-collinear
  /// layout, `q_body_sensor` empty or one finite unit quaternion per sensor) and the options
  /// (a fixed threshold finite and >= 0, a false-alarm rate in (0, 1), orientation_fixed_deg
  /// finite and > 0, noise sigmas and reference range finite and > 0); precomputes the
  /// quantiles for every count of valid and orientation sensors.
  [[nodiscard]] static Result<std::unique_ptr<ShapeDetector>> create(const RigidBody& body,
                                                                     const ShapeOptions& options = {});

  /// "shape".
  [[nodiscard]] std::string_view name() const override { return "shape"; }
  /// "mm" (the position part; the orientation part is in deg, through the accessors).
  [[nodiscard]] std::string_view unit() const override { return "mm"; }
  /// Fits and judges one snapshot; allocation-free and deterministic.
  [[nodiscard]] Decision evaluate(const BodySnapshot& snapshot) override;

  /// Which part fired on the last snapshot (None when not evaluated).
  [[nodiscard]] ShapeAlarm last_alarm() const { return last_alarm_; }
  /// The largest orientation angle of the last snapshot (deg); NaN when no orientation was
  /// compared.
  [[nodiscard]] double last_orientation_deg() const { return last_orientation_deg_; }
  /// T = sum_i r_i^2 / sigma_i^2 of the last snapshot (dimensionless); NaN when not evaluated.
  [[nodiscard]] double last_position_chi2() const { return last_chi2_; }
  /// The fitted T_frame_body of the last evaluated snapshot (identity before the first).
  [[nodiscard]] const Pose& last_fit() const { return last_fit_; }
  /// Per body sensor: residual r_i of the last snapshot (mm); NaN for sensors not fitted.
  /// Valid until the next `evaluate`.
  [[nodiscard]] std::span<const double> residuals_mm() const { return residuals_mm_; }
  /// Per body sensor: orientation angle of the last snapshot (deg); NaN where not compared.
  [[nodiscard]] std::span<const double> orientation_angles_deg() const { return angles_deg_; }
  /// Per body sensor: orientation threshold of the last snapshot (deg); NaN where not compared.
  [[nodiscard]] std::span<const double> orientation_thresholds_deg() const { return angle_thresholds_deg_; }

 private:
  ShapeDetector(const RigidBody& body, const ShapeOptions& options, std::vector<double> q_pos,
                std::vector<double> q_ori);
  void clear_last();
  [[nodiscard]] double position_quantile(std::size_t valid, std::size_t tests) const {
    return q_pos_[valid * (count_ + 2) + tests];
  }

  std::size_t count_;
  std::vector<Eigen::Vector3d> p_body_mm_;
  std::vector<Eigen::Quaterniond> q_body_sensor_;  ///< empty: no orientation part
  ShapeOptions options_;
  std::vector<double> q_pos_;  ///< chi2_{1-alpha_s(m)}(3n - 6) at [n * (count + 2) + m]; empty in fixed mode
  std::vector<double> q_ori_;  ///< chi2_{1-alpha_s(m)}(3) at [m]; empty in fixed mode

  // Per-sensor scratch and last results, sized in the factory.
  std::vector<double> sigma2_mm2_;
  std::vector<double> residuals_mm_;
  std::vector<double> angles_deg_;
  std::vector<double> angle_thresholds_deg_;
  ShapeAlarm last_alarm_ = ShapeAlarm::None;
  double last_orientation_deg_ = std::numeric_limits<double>::quiet_NaN();
  double last_chi2_ = std::numeric_limits<double>::quiet_NaN();
  Pose last_fit_;
};

}  // namespace hybridtrack::detection
