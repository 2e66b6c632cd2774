#include "hybridtrack/registration/point_registration.hpp"

#include <cmath>
#include <limits>
#include <numeric>
#include <optional>

#include <Eigen/Eigenvalues>
#include <Eigen/SVD>
#include <fmt/format.h>

namespace hybridtrack::registration {
namespace {

/// sqrt of the eigenvalues of sum_i w_i x_i x_i^T, largest first: the singular values
/// of the weighted, centred point matrix (mm).
Eigen::Vector3d spread_singular_values(const Eigen::Matrix3d& scatter) {
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(scatter, Eigen::EigenvaluesOnly);
  const Eigen::Vector3d ev = eig.eigenvalues().cwiseMax(0.0);  // ascending
  return Eigen::Vector3d(std::sqrt(ev(2)), std::sqrt(ev(1)), std::sqrt(ev(0)));
}

std::optional<Error> check_spread(const Eigen::Vector3d& sv, double min_relative_spread, double extent,
                                  const char* which) {
  if (sv(0) <= 1e-9 * (1.0 + extent)) {
    return Error{ErrorCode::Degenerate,
                 fmt::format("{} points coincide: singular values {:.4g}, {:.4g}, {:.4g} mm", which, sv(0), sv(1),
                             sv(2))};
  }
  if (sv(1) < min_relative_spread * sv(0)) {
    return Error{ErrorCode::Degenerate,
                 fmt::format("{} points are collinear: singular values {:.4g}, {:.4g}, {:.4g} mm", which, sv(0),
                             sv(1), sv(2))};
  }
  return std::nullopt;
}

}  // namespace

double RegistrationReport::estimated_fle_rms_mm() const {
  if (pair_count <= 2) return std::numeric_limits<double>::quiet_NaN();
  const auto n = static_cast<double>(pair_count);
  return fre_rms_mm * std::sqrt(n / (n - 2.0));
}

double RegistrationReport::predicted_tre_mm(const Eigen::Vector3d& p_target_in_moving, double fle_rms_mm) const {
  if (pair_count == 0) return std::numeric_limits<double>::infinity();
  const Eigen::Vector3d r = p_target_in_moving - centroid_moving;
  double sum = 0.0;
  for (int k = 0; k < 3; ++k) {
    const Eigen::Vector3d axis = principal_axes_moving.col(k);
    const double d2 = (r - r.dot(axis) * axis).squaredNorm();
    const double f2 = rms_distance_to_axes_mm(k) * rms_distance_to_axes_mm(k);
    if (f2 <= 0.0) return std::numeric_limits<double>::infinity();
    sum += d2 / f2;
  }
  return std::sqrt(fle_rms_mm * fle_rms_mm / static_cast<double>(pair_count) * (1.0 + sum / 3.0));
}

bool RegistrationReport::usable() const {
  return pair_count >= 3 && std::isfinite(fre_rms_mm) && std::isfinite(scale) && scale > 0.0 &&
         singular_values_moving(1) > 0.0;
}

std::vector<double> registration_residuals(std::span<const Eigen::Vector3d> moving,
                                           std::span<const Eigen::Vector3d> fixed, const Pose& T_fixed_moving,
                                           double scale) {
  std::vector<double> out(moving.size());
  const Eigen::Matrix3d sR = scale * T_fixed_moving.rotation_matrix();
  for (std::size_t i = 0; i < moving.size(); ++i) {
    out[i] = (fixed[i] - (sR * moving[i] + T_fixed_moving.translation())).norm();
  }
  return out;
}

Result<RegistrationReport> register_points(std::span<const Eigen::Vector3d> moving,
                                           std::span<const Eigen::Vector3d> fixed,
                                           const RegistrationOptions& options) {
  const std::size_t n = moving.size();
  if (n != fixed.size()) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("point counts differ: {} moving, {} fixed", n, fixed.size()));
  }
  if (n < 3) return fail(ErrorCode::Degenerate, fmt::format("need at least 3 point pairs, got {}", n));
  if (!options.weights.empty() && options.weights.size() != n) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("{} weights given for {} point pairs", options.weights.size(), n));
  }
  double extent = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    if (!moving[i].allFinite() || !fixed[i].allFinite()) {
      return fail(ErrorCode::InvalidArgument, fmt::format("point pair {} has a NaN or Inf coordinate", i));
    }
    extent = std::max({extent, moving[i].cwiseAbs().maxCoeff(), fixed[i].cwiseAbs().maxCoeff()});
  }
  double weight_sum = 0.0;
  for (std::size_t i = 0; i < options.weights.size(); ++i) {
    const double w = options.weights[i];
    if (!std::isfinite(w) || w < 0.0) {
      return fail(ErrorCode::InvalidArgument, fmt::format("weight {} of pair {} is not a finite value >= 0", w, i));
    }
    weight_sum += w;
  }
  if (options.weights.empty()) weight_sum = static_cast<double>(n);
  if (weight_sum <= 0.0) return fail(ErrorCode::InvalidArgument, "all weights are zero");
  const auto weight = [&](std::size_t i) { return options.weights.empty() ? 1.0 : options.weights[i]; };

  Eigen::Vector3d c_moving = Eigen::Vector3d::Zero();
  Eigen::Vector3d c_fixed = Eigen::Vector3d::Zero();
  for (std::size_t i = 0; i < n; ++i) {
    c_moving += weight(i) * moving[i];
    c_fixed += weight(i) * fixed[i];
  }
  c_moving /= weight_sum;
  c_fixed /= weight_sum;

  Eigen::Matrix3d scatter_moving = Eigen::Matrix3d::Zero();
  Eigen::Matrix3d scatter_fixed = Eigen::Matrix3d::Zero();
  Eigen::Matrix3d H = Eigen::Matrix3d::Zero();  // sum w x_moving x_fixed^T
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d x = moving[i] - c_moving;
    const Eigen::Vector3d y = fixed[i] - c_fixed;
    scatter_moving.noalias() += weight(i) * x * x.transpose();
    scatter_fixed.noalias() += weight(i) * y * y.transpose();
    H.noalias() += weight(i) * x * y.transpose();
  }
  const Eigen::Vector3d sv_moving = spread_singular_values(scatter_moving);
  const Eigen::Vector3d sv_fixed = spread_singular_values(scatter_fixed);
  if (auto e = check_spread(sv_moving, options.min_relative_spread, extent, "moving")) return std::unexpected(*e);
  if (auto e = check_spread(sv_fixed, options.min_relative_spread, extent, "fixed")) return std::unexpected(*e);

  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(H, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Eigen::Matrix3d& U = svd.matrixU();
  const Eigen::Matrix3d& V = svd.matrixV();
  Eigen::Vector3d d(1.0, 1.0, 1.0);
  const bool reflection = (V * U.transpose()).determinant() < 0.0;
  if (reflection) d(2) = -1.0;  // Umeyama: flip the axis of the smallest singular value
  const Eigen::Matrix3d R = V * d.asDiagonal() * U.transpose();

  double scale = 1.0;
  if (options.estimate_scale) scale = svd.singularValues().dot(d) / scatter_moving.trace();
  const Eigen::Vector3d t = c_fixed - scale * R * c_moving;

  auto pose = Pose::from_rotation(R, t, 1e-9);
  if (!pose) return std::unexpected(pose.error());  // unreachable for finite input

  RegistrationReport report;
  report.T_fixed_moving = *pose;
  report.scale = scale;
  report.pair_count = n;
  report.singular_values_moving = sv_moving;
  report.reflection_corrected = reflection;
  report.residuals_mm = registration_residuals(moving, fixed, *pose, scale);
  double sum_sq = 0.0;
  for (const double r : report.residuals_mm) {
    sum_sq += r * r;
    report.max_residual_mm = std::max(report.max_residual_mm, r);
  }
  report.fre_rms_mm = std::sqrt(sum_sq / static_cast<double>(n));

  // Fiducial configuration for the TRE prediction (unweighted, FWM 1998).
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  for (const auto& p : moving) centroid += p;
  centroid /= static_cast<double>(n);
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (const auto& p : moving) cov.noalias() += (p - centroid) * (p - centroid).transpose();
  cov /= static_cast<double>(n);
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
  const Eigen::Vector3d lambda = eig.eigenvalues().cwiseMax(0.0);
  report.centroid_moving = centroid;
  report.principal_axes_moving = eig.eigenvectors();
  const double total = lambda.sum();
  for (int k = 0; k < 3; ++k) report.rms_distance_to_axes_mm(k) = std::sqrt(total - lambda(k));
  return report;
}

}  // namespace hybridtrack::registration
