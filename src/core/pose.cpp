#include "hybridtrack/core/pose.hpp"

#include <cmath>

#include <fmt/format.h>

namespace hybridtrack {
namespace {

Eigen::Quaterniond canonical(Eigen::Quaterniond q) {
  q.normalize();
  if (q.w() < 0.0) q.coeffs() = -q.coeffs();
  return q;
}

bool all_finite(const auto& m) { return m.allFinite(); }

}  // namespace

Pose::Pose(const Eigen::Quaterniond& unit_q, const Eigen::Vector3d& t) : q_(canonical(unit_q)), t_(t) {}

Result<Pose> Pose::from_matrix(const Eigen::Matrix4d& T, double tolerance) {
  if (!all_finite(T)) return fail(ErrorCode::InvalidArgument, "transform matrix has a NaN or Inf entry");
  const Eigen::RowVector4d last = T.row(3);
  const double last_row_error = (last - Eigen::RowVector4d(0, 0, 0, 1)).cwiseAbs().maxCoeff();
  if (last_row_error > tolerance) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("transform matrix last row is [{} {} {} {}], expected [0 0 0 1]", last(0),
                            last(1), last(2), last(3)));
  }
  return from_rotation(T.topLeftCorner<3, 3>(), T.topRightCorner<3, 1>(), tolerance);
}

Result<Pose> Pose::from_rotation(const Eigen::Matrix3d& R, const Eigen::Vector3d& t, double tolerance) {
  if (!all_finite(R) || !all_finite(t)) {
    return fail(ErrorCode::InvalidArgument, "rotation or translation has a NaN or Inf entry");
  }
  const double ortho_error = (R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
  if (ortho_error > tolerance) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("rotation is not orthonormal: max |R^T R - I| = {:.3g} > tolerance {:.3g}",
                            ortho_error, tolerance));
  }
  const double det = R.determinant();
  if (det <= 0.0) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("rotation is a reflection: det(R) = {:.6g}", det));
  }
  return Pose(Eigen::Quaterniond(R), t);
}

Result<Pose> Pose::from_quaternion(const Eigen::Quaterniond& q, const Eigen::Vector3d& t, double tolerance) {
  if (!all_finite(q.coeffs()) || !all_finite(t)) {
    return fail(ErrorCode::InvalidArgument, "quaternion or translation has a NaN or Inf entry");
  }
  const double norm = q.norm();
  if (std::abs(norm - 1.0) > tolerance) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("quaternion (w={}, x={}, y={}, z={}) has norm {:.6g}, not 1 within {:.3g}",
                            q.w(), q.x(), q.y(), q.z(), norm, tolerance));
  }
  return Pose(q, t);
}

Result<Pose> Pose::from_rotation_vector(const Eigen::Vector3d& rotvec_rad, const Eigen::Vector3d& t) {
  if (!all_finite(rotvec_rad) || !all_finite(t)) {
    return fail(ErrorCode::InvalidArgument, "rotation vector or translation has a NaN or Inf entry");
  }
  return Pose(quaternion_exp(rotvec_rad), t);
}

Eigen::Quaterniond quaternion_exp(const Eigen::Vector3d& r) {
  const double angle = r.norm();
  if (angle < 1e-12) {
    // First-order exponential map near the identity, exact to O(angle^2).
    return Eigen::Quaterniond(1.0, 0.5 * r.x(), 0.5 * r.y(), 0.5 * r.z()).normalized();
  }
  return Eigen::Quaterniond(Eigen::AngleAxisd(angle, r / angle));
}

Eigen::Vector3d quaternion_log(const Eigen::Quaterniond& q_in) {
  Eigen::Quaterniond q = q_in;
  if (q.w() < 0.0) q.coeffs() = -q.coeffs();  // the shorter way round
  const double s = q.vec().norm();
  if (s < 1e-12) return 2.0 * q.vec();
  return (2.0 * std::atan2(s, q.w()) / s) * q.vec();
}

Eigen::Matrix4d Pose::matrix() const {
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  T.topLeftCorner<3, 3>() = q_.toRotationMatrix();
  T.topRightCorner<3, 1>() = t_;
  return T;
}

Eigen::Vector3d Pose::rotation_vector() const {
  const Eigen::AngleAxisd aa(q_);
  return aa.axis() * aa.angle();
}

Pose Pose::inverse() const {
  const Eigen::Quaterniond q_inv = q_.conjugate();
  return Pose(q_inv, -(q_inv * t_));
}

Pose Pose::operator*(const Pose& rhs) const { return Pose(q_ * rhs.q_, q_ * rhs.t_ + t_); }

Pose interpolate(const Pose& a, const Pose& b, double s) {
  const Eigen::Quaterniond q = a.rotation().slerp(s, b.rotation());
  const Eigen::Vector3d t = (1.0 - s) * a.translation() + s * b.translation();
  return Pose(q, t);  // slerp of two unit quaternions is unit
}

double translation_distance_mm(const Pose& a, const Pose& b) {
  return (a.translation() - b.translation()).norm();
}

double rotation_distance_rad(const Pose& a, const Pose& b) {
  // |<qa, qb>| = cos(theta / 2); the atan2 form keeps precision near 0 and pi.
  const Eigen::Quaterniond d = a.rotation().conjugate() * b.rotation();
  return 2.0 * std::atan2(d.vec().norm(), std::abs(d.w()));
}

double rotation_distance_deg(const Pose& a, const Pose& b) { return rad_to_deg(rotation_distance_rad(a, b)); }

}  // namespace hybridtrack
