#include "hybridtrack/registration/quaternion_fit.hpp"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>

namespace hybridtrack::registration {
namespace {

/// The 4-D cross product of a, b, c: the vector orthogonal to all three whose entries are
/// the signed 3x3 minors of the 3x4 matrix [a; b; c] (zero when they are dependent).
Eigen::Vector4d cross4(const Eigen::Vector4d& a, const Eigen::Vector4d& b, const Eigen::Vector4d& c) {
  const double m01 = b(0) * c(1) - b(1) * c(0), m02 = b(0) * c(2) - b(2) * c(0), m03 = b(0) * c(3) - b(3) * c(0);
  const double m12 = b(1) * c(2) - b(2) * c(1), m13 = b(1) * c(3) - b(3) * c(1), m23 = b(2) * c(3) - b(3) * c(2);
  return Eigen::Vector4d(a(1) * m23 - a(2) * m13 + a(3) * m12, -(a(0) * m23 - a(2) * m03 + a(3) * m02),
                         a(0) * m13 - a(1) * m03 + a(3) * m01, -(a(0) * m12 - a(1) * m02 + a(2) * m01));
}

}  // namespace

Eigen::Quaterniond best_rotation(const Eigen::Matrix3d& H, double e0) {
  const double sxx = H(0, 0), sxy = H(0, 1), sxz = H(0, 2);
  const double syx = H(1, 0), syy = H(1, 1), syz = H(1, 2);
  const double szx = H(2, 0), szy = H(2, 1), szz = H(2, 2);
  Eigen::Matrix4d N;
  N << sxx + syy + szz, syz - szy, szx - sxz, sxy - syx,  //
      syz - szy, sxx - syy - szz, sxy + syx, szx + sxz,   //
      szx - sxz, sxy + syx, -sxx + syy - szz, syz + szy,  //
      sxy - syx, szx + sxz, syz + szy, -sxx - syy + szz;
  const double c2 = -2.0 * H.squaredNorm();
  const double c1 = -8.0 * H.determinant();
  const double c0 = N.determinant();
  double x = e0;
  for (int k = 0; k < 50; ++k) {
    const double x2 = x * x;
    const double p = (x2 + c2) * x2 + c1 * x + c0;
    const double dp = (4.0 * x2 + 2.0 * c2) * x + c1;
    if (!(dp > 0.0)) break;  // at a multiple root (not for a valid layout)
    const double step = p / dp;
    x -= step;
    if (std::abs(step) <= 1e-13 * std::abs(x)) break;
  }
  // The null vector of M = N - x I: the largest column of adj(M). Column j is the 4-D cross
  // product of the other three rows (orthogonal to them, so to every row when M has rank 3).
  const Eigen::Matrix4d M = N - x * Eigen::Matrix4d::Identity();
  Eigen::Vector4d best = Eigen::Vector4d::Zero();
  for (int j = 0; j < 4; ++j) {
    const Eigen::Vector4d v = cross4(M.row((j + 1) % 4), M.row((j + 2) % 4), M.row((j + 3) % 4));
    if (v.squaredNorm() > best.squaredNorm()) best = v;
  }
  return Eigen::Quaterniond(best(0), best(1), best(2), best(3)).normalized();
}

std::optional<Pose> fit_rigid_weighted(std::span<const Eigen::Vector3d> p_body, std::span<const Eigen::Vector3d> x_frame,
                                       std::span<const double> weights) {
  const std::size_t n = std::min({p_body.size(), x_frame.size(), weights.size()});
  double weight_sum = 0.0;
  std::size_t used = 0;
  Eigen::Vector3d c_body = Eigen::Vector3d::Zero(), c_frame = Eigen::Vector3d::Zero();
  for (std::size_t i = 0; i < n; ++i) {
    if (!(weights[i] > 0.0)) continue;
    ++used;
    weight_sum += weights[i];
    c_body += weights[i] * p_body[i];
    c_frame += weights[i] * x_frame[i];
  }
  if (used < 3) return std::nullopt;
  c_body /= weight_sum;
  c_frame /= weight_sum;
  Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero(), H = Eigen::Matrix3d::Zero();
  double frame_spread = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    if (!(weights[i] > 0.0)) continue;
    const Eigen::Vector3d a = p_body[i] - c_body;
    const Eigen::Vector3d b = x_frame[i] - c_frame;
    scatter.noalias() += weights[i] * a * a.transpose();
    H.noalias() += weights[i] * a * b.transpose();
    frame_spread += weights[i] * b.squaredNorm();
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(scatter, Eigen::EigenvaluesOnly);
  const Eigen::Vector3d ev = eig.eigenvalues().cwiseMax(0.0);  // ascending
  if (!(ev(2) > 0.0) || std::sqrt(ev(1)) < 1e-6 * std::sqrt(ev(2))) return std::nullopt;
  const Eigen::Quaterniond q = best_rotation(H, 0.5 * (scatter.trace() + frame_spread));
  auto pose = Pose::from_quaternion(q, c_frame - q * c_body);
  if (!pose) return std::nullopt;
  return *pose;
}

}  // namespace hybridtrack::registration
