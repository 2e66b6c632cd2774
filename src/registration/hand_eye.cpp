#include "hybridtrack/registration/hand_eye.hpp"

#include <fmt/format.h>

#include <Eigen/Cholesky>
#include <Eigen/SVD>
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <random>

#include "robust_scale.hpp"

namespace hybridtrack::registration {
namespace {

using Matrix18d = Eigen::Matrix<double, 18, 18>;
using Matrix12d = Eigen::Matrix<double, 12, 12>;
using Vector12d = Eigen::Matrix<double, 12, 1>;

/// Condition above which the rotation null space is taken as exactly non-unique (an error, not a report).
constexpr double kSingularCondition = 1e8;

/// Current estimate of X = (R_X, t_X) and Y = (R_Y, t_Y).
struct Estimate {
  Eigen::Matrix3d R_X = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t_X = Eigen::Vector3d::Zero();
  Eigen::Matrix3d R_Y = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t_Y = Eigen::Vector3d::Zero();
};

struct ClosedForm {
  Estimate estimate;
  double condition = std::numeric_limits<double>::infinity();  ///< s_max / s_second_smallest
  bool ok = false;
};

Eigen::Matrix3d skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d S;
  S << 0.0, -v.z(), v.y(), v.z(), 0.0, -v.x(), -v.y(), v.x(), 0.0;
  return S;
}

/// Nearest rotation (Frobenius) with det +1.
Eigen::Matrix3d project_to_so3(const Eigen::Matrix3d& M) {
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(M, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
  if ((svd.matrixU() * svd.matrixV().transpose()).determinant() < 0.0) D(2, 2) = -1.0;
  return svd.matrixU() * D * svd.matrixV().transpose();
}

Eigen::Matrix3d exp_so3(const Eigen::Vector3d& w) {
  const double angle = w.norm();
  if (angle < 1e-300) return Eigen::Matrix3d::Identity();
  return Eigen::AngleAxisd(angle, w / angle).toRotationMatrix();
}

/// Shah (2013) closed form over the rows `indices`. The 9n x 18 system M = [I (x) R_A  -(R_B^T (x) I)] is
/// reduced to its 18 x 18 normal matrix M^T M; the eigenvector of the smallest eigenvalue (the right
/// singular vector of M with the smallest singular value) is
/// [vec R_X; vec R_Y] up to scale, fixed by det(R_X) = 1 (Shah's alpha), then each block is projected
/// onto SO(3). Translations: least squares of [R_A  -I] [t_X; t_Y] = R_Y t_B - t_A (pseudo-inverse).
template <class IndexRange>
ClosedForm closed_form(std::span<const Pose> A, std::span<const Pose> B, const IndexRange& indices) {
  Matrix18d N = Matrix18d::Zero();
  for (const std::size_t i : indices) {
    const Eigen::Matrix3d Ra = A[i].rotation_matrix();
    const Eigen::Matrix3d Rb = B[i].rotation_matrix();
    Eigen::Matrix<double, 9, 18> M = Eigen::Matrix<double, 9, 18>::Zero();
    for (Eigen::Index c = 0; c < 3; ++c) {
      M.block<3, 3>(3 * c, 3 * c) = Ra;  // I (x) R_A: vec(R_A R_X) column by column
      for (Eigen::Index k = 0; k < 3; ++k) {
        // (R_B^T (x) I): block (c, k) is R_B^T(c, k) I = R_B(k, c) I.
        M.block<3, 3>(3 * c, 9 + 3 * k) = -Rb(k, c) * Eigen::Matrix3d::Identity();
      }
    }
    N.noalias() += M.transpose() * M;
  }
  ClosedForm out;
  // Jacobi SVD of the symmetric normal matrix (singular values = eigenvalues, descending). Eigen's
  // tridiagonalising eigen solver trips GCC 12's -Wmaybe-uninitialized under -O2.
  const Eigen::JacobiSVD<Matrix18d> eig(N, Eigen::ComputeFullV);
  const auto& lambda = eig.singularValues();  // descending, >= 0
  const double second = lambda(16);
  out.condition = second > 0.0 ? std::sqrt(lambda(0) / second) : std::numeric_limits<double>::infinity();
  const Eigen::Matrix<double, 18, 1> v = eig.matrixV().col(17);
  Eigen::Matrix3d Xm = Eigen::Map<const Eigen::Matrix3d>(v.data());
  Eigen::Matrix3d Ym = Eigen::Map<const Eigen::Matrix3d>(v.data() + 9);
  const double det = Xm.determinant();
  if (!(std::abs(det) > 1e-30)) return out;
  const double alpha = std::copysign(1.0, det) / std::cbrt(std::abs(det));
  Xm *= alpha;
  Ym *= alpha;
  out.estimate.R_X = project_to_so3(Xm);
  out.estimate.R_Y = project_to_so3(Ym);

  Eigen::Matrix<double, 6, 6> Nt = Eigen::Matrix<double, 6, 6>::Zero();
  Eigen::Matrix<double, 6, 1> rhs = Eigen::Matrix<double, 6, 1>::Zero();
  for (const std::size_t i : indices) {
    const Eigen::Matrix3d Ra = A[i].rotation_matrix();
    Eigen::Matrix<double, 3, 6> J;
    J << Ra, -Eigen::Matrix3d::Identity();
    const Eigen::Vector3d b = out.estimate.R_Y * B[i].translation() - A[i].translation();
    Nt.noalias() += J.transpose() * J;
    rhs.noalias() += J.transpose() * b;
  }
  // Pseudo-inverse: rotation about one axis leaves t_X along it undetermined (minimum-norm answer).
  Eigen::JacobiSVD<Eigen::Matrix<double, 6, 6>> teig(Nt, Eigen::ComputeFullU | Eigen::ComputeFullV);
  teig.setThreshold(1e-12);
  const Eigen::Matrix<double, 6, 1> t = teig.solve(rhs);
  out.estimate.t_X = t.head<3>();
  out.estimate.t_Y = t.tail<3>();
  out.ok = out.estimate.R_X.allFinite() && out.estimate.R_Y.allFinite() && t.allFinite();
  return out;
}

/// Position residual at the sensor origin and rotation residual (rad) of every row.
void row_residuals(std::span<const Pose> A, std::span<const Pose> B, const Estimate& e, std::vector<double>& pos,
                   std::vector<double>& rot) {
  pos.resize(A.size());
  rot.resize(A.size());
  const Eigen::Quaterniond qX(e.R_X);
  const Eigen::Quaterniond qY(e.R_Y);
  for (std::size_t i = 0; i < A.size(); ++i) {
    const Eigen::Vector3d ax = A[i].rotation() * e.t_X + A[i].translation();
    const Eigen::Vector3d yb = qY * B[i].translation() + e.t_Y;
    pos[i] = (ax - yb).norm();
    const Eigen::Quaterniond d = (A[i].rotation() * qX).conjugate() * (qY * B[i].rotation());
    rot[i] = 2.0 * std::atan2(d.vec().norm(), std::abs(d.w()));
  }
}

struct RefineResult {
  int iterations = 0;
  bool converged = false;
};

/// Levenberg-Marquardt over [phi_X, t_X, phi_Y, t_Y] with left increments R <- exp(phi) R. Residual
/// r_ip = R_A (R_X p + t_X) + t_A - R_Y (R_B p + t_B) - t_Y for p in {0, L e_x, L e_y, L e_z}; Jacobian
/// blocks -R_A [R_X p]x, R_A, [R_Y (R_B p + t_B)]x, -I.
template <class IndexRange>
RefineResult refine(std::span<const Pose> A, std::span<const Pose> B, const IndexRange& indices, Estimate& e,
                    const HandEyeOptions& options) {
  const double L = options.lever_mm;
  const std::array<Eigen::Vector3d, 4> points = {Eigen::Vector3d::Zero(), Eigen::Vector3d(L, 0, 0),
                                                 Eigen::Vector3d(0, L, 0), Eigen::Vector3d(0, 0, L)};
  const auto cost_of = [&](const Estimate& s) {
    double c = 0.0;
    for (const std::size_t i : indices) {
      const Eigen::Matrix3d Ra = A[i].rotation_matrix();
      const Eigen::Matrix3d Rb = B[i].rotation_matrix();
      for (const Eigen::Vector3d& p : points) {
        const Eigen::Vector3d r =
            Ra * (s.R_X * p + s.t_X) + A[i].translation() - s.R_Y * (Rb * p + B[i].translation()) - s.t_Y;
        c += r.squaredNorm();
      }
    }
    return c;
  };
  RefineResult out;
  double cost = cost_of(e);
  double lambda = 1e-6;
  while (out.iterations < options.max_iterations) {
    ++out.iterations;
    Matrix12d H = Matrix12d::Zero();
    Vector12d g = Vector12d::Zero();
    for (const std::size_t i : indices) {
      const Eigen::Matrix3d Ra = A[i].rotation_matrix();
      const Eigen::Matrix3d Rb = B[i].rotation_matrix();
      for (const Eigen::Vector3d& p : points) {
        const Eigen::Vector3d xp = e.R_X * p;
        const Eigen::Vector3d yq = e.R_Y * (Rb * p + B[i].translation());
        const Eigen::Vector3d r = Ra * (xp + e.t_X) + A[i].translation() - yq - e.t_Y;
        Eigen::Matrix<double, 3, 12> J;
        J << -Ra * skew(xp), Ra, skew(yq), -Eigen::Matrix3d::Identity();
        H.noalias() += J.transpose() * J;
        g.noalias() += J.transpose() * r;
      }
    }
    bool accepted = false;
    while (!accepted) {
      Matrix12d Hd = H;
      Hd.diagonal() += lambda * H.diagonal().cwiseMax(1e-12);
      const Vector12d delta = -Hd.llt().solve(g);
      Estimate trial = e;
      trial.R_X = project_to_so3(exp_so3(delta.segment<3>(0)) * e.R_X);
      trial.t_X += delta.segment<3>(3);
      trial.R_Y = project_to_so3(exp_so3(delta.segment<3>(6)) * e.R_Y);
      trial.t_Y += delta.segment<3>(9);
      const double step_mm = std::max({L * delta.segment<3>(0).norm(), delta.segment<3>(3).norm(),
                                       L * delta.segment<3>(6).norm(), delta.segment<3>(9).norm()});
      const double trial_cost = cost_of(trial);
      if (delta.allFinite() && trial_cost <= cost) {
        e = trial;
        cost = trial_cost;
        lambda = std::max(lambda / 10.0, 1e-12);
        accepted = true;
        if (step_mm < options.step_tolerance_mm) {
          out.converged = true;
          return out;
        }
      } else {
        lambda *= 10.0;
        // No step lowers the cost: at the minimum within round-off.
        if (lambda > 1e12 || step_mm < options.step_tolerance_mm) {
          out.converged = true;
          return out;
        }
      }
    }
  }
  return out;
}

/// Largest angle (deg) of a rotation from the chordal mean of the rows, and RMS (deg) of their rotation
/// vectors about that mean off the main axis (second singular value / sqrt(n)).
std::pair<double, double> rotation_spreads_deg(std::span<const Pose> A, std::span<const std::size_t> indices) {
  Eigen::Matrix3d sum = Eigen::Matrix3d::Zero();
  for (const std::size_t i : indices) sum += A[i].rotation_matrix();
  const Eigen::Quaterniond q_mean(project_to_so3(sum));
  Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero();  // W^T W of the stacked rotation vectors W (rad)
  double spread = 0.0;
  for (const std::size_t i : indices) {
    const Eigen::AngleAxisd aa(q_mean.conjugate() * A[i].rotation());
    spread = std::max(spread, aa.angle());
    const Eigen::Vector3d w = aa.angle() * aa.axis();
    scatter.noalias() += w * w.transpose();
  }
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(scatter);  // eigenvalues of W^T W = squared singular values of W
  const double axis_spread = std::sqrt(svd.singularValues()(1) / static_cast<double>(indices.size()));
  return {rad_to_deg(spread), rad_to_deg(axis_spread)};
}

Pose to_pose(const Eigen::Matrix3d& R, const Eigen::Vector3d& t) {
  return *Pose::from_quaternion(Eigen::Quaterniond(R).normalized(), t);
}

}  // namespace

std::string HandEyeReport::degeneracy() const {
  const std::size_t kept = pose_count - rejected.size();
  if (kept < 3) return fmt::format("only {} of {} poses kept; at least 3 are needed", kept, pose_count);
  if (rotation_spread_deg < min_rotation_spread_deg) {
    return fmt::format(
        "too little rotation: the optical marker rotations lie within {:.3g} deg of their mean "
        "(need >= {:.3g} deg); X and Y are undetermined, rotate the tool more",
        rotation_spread_deg, min_rotation_spread_deg);
  }
  if (rotation_axis_spread_deg < min_axis_spread_deg) {
    return fmt::format(
        "rotations about one axis only: RMS rotation off the main axis {:.3g} deg (need >= {:.3g} "
        "deg, total spread {:.3g} deg); X and Y are undetermined about and along that axis",
        rotation_axis_spread_deg, min_axis_spread_deg, rotation_spread_deg);
  }
  if (!std::isfinite(condition) || condition > max_condition) {
    return fmt::format(
        "rotation system poorly conditioned: condition {:.3g} exceeds {:.3g} (rotation spread "
        "{:.3g} deg, off-axis {:.3g} deg)",
        condition, max_condition, rotation_spread_deg, rotation_axis_spread_deg);
  }
  if (!std::isfinite(position_residual_rms_mm) || position_residual_rms_mm > max_position_rms_mm) {
    return fmt::format(
        "position residual RMS {:.3g} mm exceeds {:.3g} mm: the sensor is not rigid on the marker "
        "or the poses are not paired",
        position_residual_rms_mm, max_position_rms_mm);
  }
  if (2 * rejected.size() >= pose_count) {
    return fmt::format("{} of {} poses rejected as outliers", rejected.size(), pose_count);
  }
  if (!converged) return fmt::format("refinement did not converge in {} iterations", iterations);
  if (!T_marker_sensor.translation().allFinite() || !T_opt_em.translation().allFinite()) {
    return "solution is not finite";
  }
  return {};
}

bool HandEyeReport::usable() const {
  return degeneracy().empty();
}

Result<HandEyeReport> solve_hand_eye(std::span<const Pose> A, std::span<const Pose> B, const HandEyeOptions& options) {
  const std::size_t n = A.size();
  if (B.size() != n) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("hand-eye calibration needs paired poses: {} optical, {} EM", n, B.size()));
  }
  if (n < 3) return fail(ErrorCode::Degenerate, fmt::format("hand-eye calibration needs at least 3 poses, got {}", n));
  if (!(options.lever_mm > 0.0) || !std::isfinite(options.lever_mm)) {
    return fail(ErrorCode::InvalidArgument, fmt::format("lever_mm must be positive, got {}", options.lever_mm));
  }
  std::vector<std::size_t> all(n);
  for (std::size_t i = 0; i < n; ++i) all[i] = i;

  const auto singular_error = [&](const std::vector<std::size_t>& rows, double condition) {
    const auto [spread, axis_spread] = rotation_spreads_deg(A, rows);
    return fail(ErrorCode::Degenerate,
                fmt::format("rotations do not determine X and Y: condition {:.3g} of the rotation system over {} "
                            "poses (rotation spread {:.3g} deg, off the main axis {:.3g} deg); rotate about at "
                            "least two axes",
                            condition, rows.size(), spread, axis_spread));
  };

  std::vector<std::size_t> inliers = all;
  ClosedForm fit = closed_form(A, B, all);
  if (!fit.ok || !(fit.condition < kSingularCondition)) return singular_error(all, fit.condition);
  std::vector<double> pos;
  std::vector<double> rot;

  if (options.robust) {
    std::vector<double> scratch;
    std::mt19937_64 rng(options.seed);
    double best_score = std::numeric_limits<double>::infinity();
    double best_pos_median = 0.0;
    double best_rot_median = 0.0;
    for (std::size_t trial = 0; trial < options.max_trials; ++trial) {
      const auto subset = detail::draw_distinct<3>(n, rng);
      const ClosedForm s = closed_form(A, B, subset);
      if (!s.ok || !(s.condition < 1e3)) continue;  // too little rotation inside the subset
      row_residuals(A, B, s.estimate, pos, rot);
      const double pos_median = detail::median(pos, scratch);
      const double rot_median = detail::median(rot, scratch);
      const double score = pos_median + options.lever_mm * rot_median;
      if (score < best_score) {
        best_score = score;
        best_pos_median = pos_median;
        best_rot_median = rot_median;
        fit = s;
      }
    }
    if (!std::isfinite(best_score)) {
      return fail(ErrorCode::Degenerate, fmt::format("no 3-pose subset with enough rotation among {} poses in {} "
                                                     "trials",
                                                     n, options.max_trials));
    }
    double pos_threshold = std::max(options.min_position_threshold_mm,
                                    options.cutoff_sigma * detail::sigma_from_median_norm(best_pos_median, n, 12));
    double rot_threshold = std::max(deg_to_rad(options.min_rotation_threshold_deg),
                                    options.cutoff_sigma * detail::sigma_from_median_norm(best_rot_median, n, 12));
    row_residuals(A, B, fit.estimate, pos, rot);
    inliers.clear();
    for (int iteration = 0; iteration < 20; ++iteration) {
      std::vector<std::size_t> next;
      for (std::size_t i = 0; i < n; ++i)
        if (pos[i] <= pos_threshold && rot[i] <= rot_threshold) next.push_back(i);
      if (next == inliers) break;
      if (next.size() < 3) {
        return fail(ErrorCode::Degenerate,
                    fmt::format("only {} of {} poses within the inlier cuts {:.3g} mm / {:.3g} deg", next.size(), n,
                                pos_threshold, rad_to_deg(rot_threshold)));
      }
      inliers = std::move(next);
      fit = closed_form(A, B, inliers);
      if (!fit.ok || !(fit.condition < kSingularCondition)) return singular_error(inliers, fit.condition);
      if (options.refine) refine(A, B, inliers, fit.estimate, options);
      row_residuals(A, B, fit.estimate, pos, rot);
      double pos_sq = 0.0;
      double rot_sq = 0.0;
      for (const std::size_t i : inliers) {
        pos_sq += pos[i] * pos[i];
        rot_sq += rot[i] * rot[i];
      }
      const double m = static_cast<double>(inliers.size());
      // Each 3-D residual block absorbs about half of the 12 parameters.
      pos_threshold =
          std::max(options.min_position_threshold_mm,
                   options.cutoff_sigma * detail::sigma_from_rms_norm(std::sqrt(pos_sq / m), inliers.size(), 6));
      rot_threshold =
          std::max(deg_to_rad(options.min_rotation_threshold_deg),
                   options.cutoff_sigma * detail::sigma_from_rms_norm(std::sqrt(rot_sq / m), inliers.size(), 6));
    }
  }

  HandEyeReport report;
  // Final fit on the kept rows: closed form, then refinement from it.
  fit = closed_form(A, B, inliers);
  if (!fit.ok || !(fit.condition < kSingularCondition)) return singular_error(inliers, fit.condition);
  if (options.refine) {
    const RefineResult rr = refine(A, B, inliers, fit.estimate, options);
    report.iterations = rr.iterations;
    report.converged = rr.converged;
  }
  row_residuals(A, B, fit.estimate, pos, rot);

  report.T_marker_sensor = to_pose(fit.estimate.R_X, fit.estimate.t_X);
  report.T_opt_em = to_pose(fit.estimate.R_Y, fit.estimate.t_Y);
  report.pose_count = n;
  report.condition = fit.condition;
  const auto [spread, axis_spread] = rotation_spreads_deg(A, inliers);
  report.rotation_spread_deg = spread;
  report.rotation_axis_spread_deg = axis_spread;
  report.min_rotation_spread_deg = options.min_rotation_spread_deg;
  report.min_axis_spread_deg = options.min_axis_spread_deg;
  report.max_condition = options.max_condition;
  report.max_position_rms_mm = options.max_position_rms_mm;

  std::vector<double> kept;
  double sum_sq = 0.0;
  for (const std::size_t i : inliers) {
    kept.push_back(pos[i]);
    sum_sq += pos[i] * pos[i];
    report.position_residual_max_mm = std::max(report.position_residual_max_mm, pos[i]);
  }
  std::vector<double> scratch;
  report.position_residual_median_mm = detail::median(kept, scratch);
  report.position_residual_rms_mm = std::sqrt(sum_sq / static_cast<double>(inliers.size()));
  for (std::size_t i = 0, k = 0; i < n; ++i) {
    if (k < inliers.size() && inliers[k] == i) {
      ++k;
    } else {
      report.rejected.push_back(i);
    }
  }
  report.position_residuals_mm = std::move(pos);
  report.rotation_residuals_deg.resize(n);
  for (std::size_t i = 0; i < n; ++i) report.rotation_residuals_deg[i] = rad_to_deg(rot[i]);
  return report;
}

}  // namespace hybridtrack::registration
