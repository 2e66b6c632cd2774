#pragma once
/// A rigid transform in SE(3). Frames go in the variable name: `T_opt_em` maps points
/// from the EM frame into the optical frame, `p_opt = T_opt_em * p_em`, and chains read
/// `T_a_c = T_a_b * T_b_c`. Translations are millimetres, angles radians.

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "hybridtrack/core/error.hpp"

namespace hybridtrack {

/// Largest |R^T R - I| entry (and |‖q‖ - 1|) accepted by the validating factories by
/// default. Computed rotations are far better than this; raw input may be worse.
inline constexpr double kOrthonormalityTolerance = 1e-6;

/// Tolerance for rotations read from text files written with few digits (a quaternion
/// printed with 4 decimals is off by up to ~2e-4). The rotation is re-orthonormalised.
inline constexpr double kTextRotationTolerance = 2e-3;

/// A rigid transform: a unit quaternion (kept with w >= 0) and a translation in mm.
/// Every `Pose` holds a proper rotation; raw input enters through the validating
/// factories, which reject NaN/Inf, reflections and non-orthonormal matrices.
class Pose {
 public:
  /// The identity transform.
  Pose() = default;

  /// The identity transform.
  [[nodiscard]] static Pose identity() { return Pose{}; }

  /// From a homogeneous 4x4 matrix (mm). Fails on NaN/Inf, a last row other than
  /// [0 0 0 1], det(R) <= 0, or an orthonormality error above `tolerance`.
  [[nodiscard]] static Result<Pose> from_matrix(const Eigen::Matrix4d& T,
                                                double tolerance = kOrthonormalityTolerance);

  /// From a rotation matrix and a translation (mm); the same checks as `from_matrix`.
  [[nodiscard]] static Result<Pose> from_rotation(const Eigen::Matrix3d& R,
                                                  const Eigen::Vector3d& t,
                                                  double tolerance = kOrthonormalityTolerance);

  /// From a quaternion (need not be exactly unit: |‖q‖ - 1| <= tolerance) and a
  /// translation (mm). Fails on NaN/Inf or a norm outside the tolerance.
  [[nodiscard]] static Result<Pose> from_quaternion(const Eigen::Quaterniond& q,
                                                    const Eigen::Vector3d& t,
                                                    double tolerance = kOrthonormalityTolerance);

  /// From a rotation vector (axis times angle, rad) and a translation (mm): the exponential
  /// map of SO(3) times R^3. Fails only on NaN/Inf.
  [[nodiscard]] static Result<Pose> from_rotation_vector(const Eigen::Vector3d& rotvec_rad,
                                                         const Eigen::Vector3d& t);

  /// The rotation as a unit quaternion with w >= 0.
  [[nodiscard]] const Eigen::Quaterniond& rotation() const { return q_; }
  /// The rotation as a 3x3 matrix.
  [[nodiscard]] Eigen::Matrix3d rotation_matrix() const { return q_.toRotationMatrix(); }
  /// The translation in mm.
  [[nodiscard]] const Eigen::Vector3d& translation() const { return t_; }
  /// The homogeneous 4x4 matrix.
  [[nodiscard]] Eigen::Matrix4d matrix() const;
  /// The rotation as a rotation vector (axis times angle, rad, angle in [0, pi]).
  [[nodiscard]] Eigen::Vector3d rotation_vector() const;

  /// The inverse: if this is `T_a_b`, the result is `T_b_a`.
  [[nodiscard]] Pose inverse() const;
  /// Composition: `T_a_b * T_b_c = T_a_c`.
  [[nodiscard]] Pose operator*(const Pose& rhs) const;
  /// Maps a point (mm): `p_a = T_a_b * p_b`.
  [[nodiscard]] Eigen::Vector3d operator*(const Eigen::Vector3d& p) const { return q_ * p + t_; }

 private:
  friend Pose interpolate(const Pose& a, const Pose& b, double s);
  Pose(const Eigen::Quaterniond& unit_q, const Eigen::Vector3d& t);

  Eigen::Quaterniond q_ = Eigen::Quaterniond::Identity();
  Eigen::Vector3d t_ = Eigen::Vector3d::Zero();
};

/// Interpolates from `a` (s = 0) to `b` (s = 1): slerp of the rotation along the shorter
/// arc, lerp of the translation. `s` outside [0, 1] extrapolates.
[[nodiscard]] Pose interpolate(const Pose& a, const Pose& b, double s);

/// Distance between the translations of `a` and `b` (mm).
[[nodiscard]] double translation_distance_mm(const Pose& a, const Pose& b);

/// Angle of the relative rotation a^-1 b (rad, in [0, pi]).
[[nodiscard]] double rotation_distance_rad(const Pose& a, const Pose& b);

/// Angle of the relative rotation a^-1 b (degrees, in [0, 180]).
[[nodiscard]] double rotation_distance_deg(const Pose& a, const Pose& b);

/// Degrees from radians and back, for the edges of the program.
/// The unit quaternion of a rotation vector (axis times angle, rad): the exponential map of
/// SO(3), first order near the identity. For a finite vector.
[[nodiscard]] Eigen::Quaterniond quaternion_exp(const Eigen::Vector3d& rotvec_rad);
/// The rotation vector (rad, angle in [0, pi]) of a unit quaternion: the logarithm of SO(3).
[[nodiscard]] Eigen::Vector3d quaternion_log(const Eigen::Quaterniond& q);

[[nodiscard]] constexpr double rad_to_deg(double rad) { return rad * 57.29577951308232; }
[[nodiscard]] constexpr double deg_to_rad(double deg) { return deg / 57.29577951308232; }

}  // namespace hybridtrack
