#pragma once
/// What a simulated DC-pulsed EM tracker computes from a measured 3x3 coupling matrix: the
/// 6-DOF sensor pose under the IDEAL free-space dipole model (ideal orthogonal unit-gain coils,
/// no distorters). Whatever the real field has beyond that model (coil errors, ferromagnetic
/// distortion, noise) becomes pose error, as on the real device.
///
/// Model (frames and units as in `em_field.hpp`): for the sensor at p (emitter frame, mm) with
/// orientation R = R_emitter_sensor,
///   S_model(p, R) = R^T K (3 p^ p^T - I) / |p|^3,  K = kDipoleConstant * coil_moment (fu mm^3).
/// Since (3 p^ p^T - I)^2 = 3 p^ p^T + I, S^T S = K^2 (3 p^ p^T + I) / |p|^6 does not depend on R:
/// its trace gives the range and its largest eigenvector the direction up to sign (Raab, Blood,
/// Steiner, Jones, "Magnetic position and orientation tracking system", IEEE Trans. Aerosp.
/// Electron. Syst. AES-15(5), 1979). The model is even in p, hence the hemisphere option.

#include <Eigen/Core>
#include <cstdint>
#include <string_view>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/core/pose.hpp"
#include "hybridtrack/sim/em_field.hpp"

namespace hybridtrack::sim {

/// The half-space of the emitter frame the sensor is assumed to be in (S(p) = S(-p)). Axes
/// follow the Flock of Birds convention: x forward, y right, z DOWN.
enum class Hemisphere : std::uint8_t {
  Forward,  ///< p . (+x) > 0
  Aft,      ///< p . (-x) > 0
  Upper,    ///< p . (-z) > 0 (z points down)
  Lower,    ///< p . (+z) > 0
  Left,     ///< p . (-y) > 0
  Right,    ///< p . (+y) > 0
};

/// Unit vector (emitter frame) into the hemisphere: Forward = +x, Aft = -x, Upper = -z,
/// Lower = +z, Left = -y, Right = +y.
[[nodiscard]] Eigen::Vector3d hemisphere_axis(Hemisphere hemisphere) noexcept;

/// Lower-case name ("forward", "aft", ...).
[[nodiscard]] std::string_view to_string(Hemisphere hemisphere) noexcept;

/// Settings of `solve_pose`.
struct EmSolverOptions {
  double coil_moment = kDefaultCoilMoment;      ///< moment the ideal model assumes per coil (A mm^2), > 0
  Hemisphere hemisphere = Hemisphere::Forward;  ///< half-space the solution is put in
  int max_iterations = 50;                      ///< cap on Levenberg-Marquardt iterations, >= 1
  double step_tolerance_mm = 1e-7;              ///< converged when |dp| < this (mm) ...
  double step_tolerance_rad = 1e-9;             ///< ... and |d theta| < this (rad)
  /// `usable()` requires field_residual <= this (relative). Noise at the Flock of Birds level
  /// (`field_noise_sigma`) leaves ~0.1 % at 305 mm and ~0.7 % at 600 mm; a 150 x 10 mm steel rod
  /// 70 mm from a sensor at 305 mm leaves ~3.5 %. The default only rejects gross misfits.
  double max_field_residual = 0.2;
};

/// Why `solve_pose` stopped.
enum class EmTermination : std::uint8_t {
  Converged,      ///< the last step was below both step tolerances (or at the rounding floor)
  MaxIterations,  ///< `max_iterations` reached before convergence
  Stalled,        ///< no step reduced the misfit even with heavy damping
};

/// Lower-case name ("converged", "max iterations", "stalled").
[[nodiscard]] std::string_view to_string(EmTermination termination) noexcept;

/// Result of one pose solve. Check `usable()` before using the pose.
struct [[nodiscard]] EmSolveReport {
  Pose T_emitter_sensor;        ///< sensor frame into the emitter frame (mm), in the chosen hemisphere
  double field_residual = 0.0;  ///< ||S - S_model||_F / ||S||_F at the solution (dimensionless)
  int iterations = 0;           ///< Levenberg-Marquardt iterations taken (accepted or not)
  bool converged = false;       ///< termination == Converged
  EmTermination termination = EmTermination::MaxIterations;
  double max_field_residual = 0.2;  ///< the threshold `usable()` applies (copied from the options)

  /// Converged, finite, and field_residual <= max_field_residual.
  [[nodiscard]] bool usable() const;
};

/// The ideal model matrix S_model(p, R) = R^T K (3 p^ p^T - I) / |p|^3 (fu); equals
/// `coupling(EmEmitter{coil_moment}, T_emitter_sensor)` for an ideal emitter.
[[nodiscard]] Eigen::Matrix3d ideal_coupling(const Pose& T_emitter_sensor, double coil_moment);

/// Closed-form pose (Raab et al. 1979) from S: range r = (6 K^2 / ||S||_F^2)^(1/6), direction
/// = eigenvector of S^T S with the largest eigenvalue, put in `hemisphere`; orientation
/// R = (S A^-1 r^3 / K)^T projected onto SO(3) by SVD, A^-1 = 1.5 p^ p^T - I. Exact without noise
/// and distortion. Fails on non-finite or all-zero S or coil_moment <= 0.
[[nodiscard]] Result<Pose> closed_form_pose(const Eigen::Matrix3d& S_measured, double coil_moment,
                                            Hemisphere hemisphere);

/// Pose from a measured coupling matrix (fu, sensor frame, columns = coils): the closed form,
/// then Levenberg-Marquardt over 6 DOF (position increment in mm, right rotation increment
/// R <- R exp([d theta]x) in rad) minimising ||S_measured - S_model(p, R)||_F^2 with the analytic
/// Jacobian, stopping when a step is below both tolerances (or its predicted misfit decrease is
/// below 1e-13 of the misfit, i.e. at the rounding floor) or at `max_iterations`; the result
/// is put in `options.hemisphere`. No heap allocation on success. Fails (InvalidArgument or
/// Degenerate) on non-finite or zero S or invalid options; a fit that does not converge is a
/// report with `converged == false`, not an error.
[[nodiscard]] Result<EmSolveReport> solve_pose(const Eigen::Matrix3d& S_measured, const EmSolverOptions& options);

/// Predicted pose jitter for iid Gaussian noise on the entries of S (linearised least squares,
/// covariance sigma^2 (J^T J)^-1 at range `range_mm`; independent of direction and orientation).
struct EmJitter {
  double position_rms_mm = 0.0;  ///< sqrt(E |dp|^2), 3-D position RMS (mm)
  double angle_rms_rad = 0.0;    ///< sqrt(E |d theta|^2), RMS rotation angle (rad)
};

/// Jitter predicted for noise `sigma_fu` per entry of S at `range_mm` (mm) from an emitter of
/// `coil_moment` (A mm^2). Because |S| ~ K / r^3 and dS/dp ~ K / r^4, position jitter grows as
/// r^4 and angle jitter as r^3 (and both as sigma / K).
[[nodiscard]] EmJitter predicted_jitter(double coil_moment, double sigma_fu, double range_mm);

/// Per-entry noise sigma (fu) that gives a 3-D position jitter of `position_rms_mm` at
/// `range_mm`: by default the Flock of Birds resolution, 0.5 mm at 305 mm (12 in). The angle
/// jitter that comes with it is `predicted_jitter(coil_moment, sigma, range_mm).angle_rms_rad`
/// (0.19 deg at 305 mm, matching the nominal 0.2 deg). Jitter then grows as range^4
/// (position) and range^3 (angle).
[[nodiscard]] double field_noise_sigma(double coil_moment, double position_rms_mm = 0.5, double range_mm = 305.0);

}  // namespace hybridtrack::sim
