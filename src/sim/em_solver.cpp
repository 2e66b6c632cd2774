#include "hybridtrack/sim/em_solver.hpp"

#include <fmt/format.h>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/SVD>
#include <cmath>

namespace hybridtrack::sim {
namespace {

using Vector6d = Eigen::Matrix<double, 6, 1>;
using Vector9d = Eigen::Matrix<double, 9, 1>;
using Matrix6d = Eigen::Matrix<double, 6, 6>;
using Jacobian = Eigen::Matrix<double, 9, 6>;

Eigen::Matrix3d skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d m;
  m << 0.0, -v.z(), v.y(), v.z(), 0.0, -v.x(), -v.y(), v.x(), 0.0;
  return m;
}

/// M(p) = K (3 p p^T / |p|^5 - I / |p|^3), emitter frame (fu).
Eigen::Matrix3d model_field(const Eigen::Vector3d& p, double K) {
  const double r2 = p.squaredNorm();
  const double r = std::sqrt(r2);
  const double inv_r3 = 1.0 / (r2 * r);
  const double inv_r5 = inv_r3 / r2;
  return K * (3.0 * inv_r5 * (p * p.transpose()) - inv_r3 * Eigen::Matrix3d::Identity());
}

/// S_model = R^T M(p) and, if `J` is given, its Jacobian w.r.t. (dp, d theta) with the right
/// perturbation R exp([d theta]x): dS/dp_k = R^T dM/dp_k, dS/d theta_k = -[e_k]x S.
Eigen::Matrix3d evaluate(const Eigen::Vector3d& p, const Eigen::Matrix3d& R, double K, Jacobian* J) {
  Eigen::Matrix3d S = R.transpose() * model_field(p, K);
  if (J == nullptr) return S;
  const double r2 = p.squaredNorm();
  const double r = std::sqrt(r2);
  const double inv_r5 = 1.0 / (r2 * r2 * r);
  const double inv_r7 = inv_r5 / r2;
  const Eigen::Matrix3d ppT = p * p.transpose();
  for (int k = 0; k < 3; ++k) {
    const Eigen::Vector3d e = Eigen::Vector3d::Unit(k);
    const Eigen::Matrix3d dM = K * (3.0 * inv_r5 * (e * p.transpose() + p * e.transpose()) -
                                    15.0 * p(k) * inv_r7 * ppT + 3.0 * p(k) * inv_r5 * Eigen::Matrix3d::Identity());
    const Eigen::Matrix3d dS_dp = R.transpose() * dM;
    const Eigen::Matrix3d dS_dtheta = -skew(e) * S;
    J->col(k) = Eigen::Map<const Vector9d>(dS_dp.data());
    J->col(3 + k) = Eigen::Map<const Vector9d>(dS_dtheta.data());
  }
  return S;
}

Eigen::Quaterniond exp_so3(const Eigen::Vector3d& theta) {
  const double angle = theta.norm();
  if (angle < 1e-12) return Eigen::Quaterniond(1.0, 0.5 * theta.x(), 0.5 * theta.y(), 0.5 * theta.z()).normalized();
  return Eigen::Quaterniond(Eigen::AngleAxisd(angle, theta / angle));
}

Result<void> check_input(const Eigen::Matrix3d& S, double coil_moment) {
  if (!S.allFinite()) return fail(ErrorCode::InvalidArgument, "coupling matrix has a NaN or Inf entry");
  if (!(std::isfinite(coil_moment) && coil_moment > 0.0)) {
    return fail(ErrorCode::InvalidArgument, fmt::format("coil moment {} is not positive", coil_moment));
  }
  if (S.norm() == 0.0) return fail(ErrorCode::Degenerate, "coupling matrix is zero: no field measured");
  return {};
}

}  // namespace

Eigen::Vector3d hemisphere_axis(Hemisphere hemisphere) noexcept {
  switch (hemisphere) {
    case Hemisphere::Forward:
      return Eigen::Vector3d::UnitX();
    case Hemisphere::Aft:
      return -Eigen::Vector3d::UnitX();
    case Hemisphere::Upper:
      return -Eigen::Vector3d::UnitZ();
    case Hemisphere::Lower:
      return Eigen::Vector3d::UnitZ();
    case Hemisphere::Left:
      return -Eigen::Vector3d::UnitY();
    case Hemisphere::Right:
      return Eigen::Vector3d::UnitY();
  }
  return Eigen::Vector3d::UnitX();
}

std::string_view to_string(Hemisphere hemisphere) noexcept {
  switch (hemisphere) {
    case Hemisphere::Forward:
      return "forward";
    case Hemisphere::Aft:
      return "aft";
    case Hemisphere::Upper:
      return "upper";
    case Hemisphere::Lower:
      return "lower";
    case Hemisphere::Left:
      return "left";
    case Hemisphere::Right:
      return "right";
  }
  return "unknown";
}

std::string_view to_string(EmTermination termination) noexcept {
  switch (termination) {
    case EmTermination::Converged:
      return "converged";
    case EmTermination::MaxIterations:
      return "max iterations";
    case EmTermination::Stalled:
      return "stalled";
  }
  return "unknown";
}

bool EmSolveReport::usable() const {
  return converged && std::isfinite(field_residual) && field_residual <= max_field_residual &&
         T_emitter_sensor.translation().allFinite();
}

Eigen::Matrix3d ideal_coupling(const Pose& T_emitter_sensor, double coil_moment) {
  return evaluate(T_emitter_sensor.translation(), T_emitter_sensor.rotation_matrix(), kDipoleConstant * coil_moment,
                  nullptr);
}

Result<Pose> closed_form_pose(const Eigen::Matrix3d& S_measured, double coil_moment, Hemisphere hemisphere) {
  if (Result<void> ok = check_input(S_measured, coil_moment); !ok) return std::unexpected(ok.error());
  const double K = kDipoleConstant * coil_moment;
  // ||S||_F^2 = tr(S^T S) = 6 K^2 / r^6.
  const double range = std::pow(6.0 * K * K / S_measured.squaredNorm(), 1.0 / 6.0);
  const Eigen::Matrix3d StS = S_measured.transpose() * S_measured;
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eigen(StS);
  Eigen::Vector3d direction = eigen.eigenvectors().col(2);  // eigenvalue 4 K^2 / r^6, the largest
  if (direction.dot(hemisphere_axis(hemisphere)) < 0.0) direction = -direction;
  // S = R^T (K / r^3) A, A = 3 u u^T - I, A^-1 = 1.5 u u^T - I  =>  R^T = S A^-1 r^3 / K.
  const Eigen::Matrix3d A_inv = 1.5 * (direction * direction.transpose()) - Eigen::Matrix3d::Identity();
  const Eigen::Matrix3d Rt_raw = (range * range * range / K) * (S_measured * A_inv);
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(Rt_raw, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
  D(2, 2) = (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0.0 ? -1.0 : 1.0;
  const Eigen::Matrix3d Rt = svd.matrixU() * D * svd.matrixV().transpose();
  return Pose::from_rotation(Rt.transpose(), range * direction);
}

Result<EmSolveReport> solve_pose(const Eigen::Matrix3d& S_measured, const EmSolverOptions& options) {
  if (options.max_iterations < 1) {
    return fail(ErrorCode::InvalidArgument, fmt::format("max_iterations {} is less than 1", options.max_iterations));
  }
  if (!(options.step_tolerance_mm > 0.0) || !(options.step_tolerance_rad > 0.0)) {
    return fail(ErrorCode::InvalidArgument, fmt::format("step tolerances {} mm, {} rad must be positive",
                                                        options.step_tolerance_mm, options.step_tolerance_rad));
  }
  Result<Pose> initial = closed_form_pose(S_measured, options.coil_moment, options.hemisphere);
  if (!initial) return std::unexpected(initial.error());

  const double K = kDipoleConstant * options.coil_moment;
  const Eigen::Map<const Vector9d> s_measured(S_measured.data());
  Eigen::Vector3d p = initial->translation();
  Eigen::Quaterniond q = initial->rotation();
  Jacobian J;
  Eigen::Matrix3d S_model = evaluate(p, q.toRotationMatrix(), K, &J);
  Vector9d residual = Eigen::Map<const Vector9d>(S_model.data()) - s_measured;
  double cost = residual.squaredNorm();

  // Levenberg-Marquardt with Marquardt's diagonal scaling; lambda adapts by factors of 10.
  constexpr double kLambdaInitial = 1e-4;
  constexpr double kLambdaMax = 1e10;
  constexpr double kLambdaConvergenceLimit = 1.0;  // a small step counts as convergence only if not over-damped
  constexpr double kRelativeDecreaseFloor = 1e-13;
  double lambda = kLambdaInitial;
  EmSolveReport report;
  report.max_field_residual = options.max_field_residual;
  report.termination = EmTermination::MaxIterations;
  for (int iteration = 1; iteration <= options.max_iterations; ++iteration) {
    report.iterations = iteration;
    const Matrix6d JtJ = J.transpose() * J;
    const Vector6d gradient = J.transpose() * residual;
    Matrix6d damped = JtJ;
    damped.diagonal() += lambda * JtJ.diagonal();
    const Vector6d step = -damped.ldlt().solve(gradient);
    const Eigen::Vector3d dp = step.head<3>();
    const Eigen::Vector3d dtheta = step.tail<3>();
    const Eigen::Vector3d p_new = p + dp;
    const Eigen::Quaterniond q_new = (q * exp_so3(dtheta)).normalized();
    const Eigen::Matrix3d S_new = evaluate(p_new, q_new.toRotationMatrix(), K, nullptr);
    const Vector9d residual_new = Eigen::Map<const Vector9d>(S_new.data()) - s_measured;
    const double cost_new = residual_new.squaredNorm();
    // Converged when the step is below both tolerances, or when the linear model predicts a
    // misfit decrease below the rounding of the misfit itself (a smaller step cannot be judged).
    const double predicted_decrease = -(2.0 * gradient.dot(step) + step.dot(JtJ * step));
    const bool small_step = (dp.norm() < options.step_tolerance_mm && dtheta.norm() < options.step_tolerance_rad) ||
                            predicted_decrease <= kRelativeDecreaseFloor * cost;
    const bool finite_step = step.allFinite() && std::isfinite(cost_new);
    if (finite_step && cost_new <= cost) {
      p = p_new;
      q = q_new;
      S_model = evaluate(p, q.toRotationMatrix(), K, &J);
      residual = Eigen::Map<const Vector9d>(S_model.data()) - s_measured;
      cost = residual.squaredNorm();
      lambda = std::max(lambda * 0.1, 1e-12);
      if (small_step) {
        report.termination = EmTermination::Converged;
        break;
      }
    } else {
      if (finite_step && small_step && lambda <= kLambdaConvergenceLimit) {
        // At the rounding floor: no reduction possible, and the undamped step is negligible.
        report.termination = EmTermination::Converged;
        break;
      }
      lambda *= 10.0;
      if (lambda > kLambdaMax) {
        report.termination = EmTermination::Stalled;
        break;
      }
    }
  }
  // S(p) = S(-p): report the solution in the configured hemisphere.
  if (p.dot(hemisphere_axis(options.hemisphere)) < 0.0) p = -p;
  report.converged = report.termination == EmTermination::Converged;
  report.field_residual = std::sqrt(cost) / S_measured.norm();
  Result<Pose> pose = Pose::from_quaternion(q, p);
  if (!pose) return std::unexpected(pose.error().with_context("EM solve produced a non-finite pose"));
  report.T_emitter_sensor = *pose;
  return report;
}

EmJitter predicted_jitter(double coil_moment, double sigma_fu, double range_mm) {
  Jacobian J;
  (void)evaluate(Eigen::Vector3d(range_mm, 0.0, 0.0), Eigen::Matrix3d::Identity(), kDipoleConstant * coil_moment, &J);
  const Matrix6d JtJ = J.transpose() * J;
  const Matrix6d covariance = (sigma_fu * sigma_fu) * JtJ.inverse();
  EmJitter jitter;
  jitter.position_rms_mm = std::sqrt(covariance.topLeftCorner<3, 3>().trace());
  jitter.angle_rms_rad = std::sqrt(covariance.bottomRightCorner<3, 3>().trace());
  return jitter;
}

double field_noise_sigma(double coil_moment, double position_rms_mm, double range_mm) {
  return position_rms_mm / predicted_jitter(coil_moment, 1.0, range_mm).position_rms_mm;
}

}  // namespace hybridtrack::sim
