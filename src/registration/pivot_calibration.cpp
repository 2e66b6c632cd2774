#include "hybridtrack/registration/pivot_calibration.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>

#include <Eigen/Eigenvalues>
#include <Eigen/SVD>
#include <fmt/format.h>

#include "robust_scale.hpp"

namespace hybridtrack::registration {
namespace {

/// Least-squares solution over a subset of poses through the 6x6 normal equations
/// A^T A = [n I, -sum R^T; -sum R, n I], A^T b = [-sum R^T t; sum t].
struct PivotSolve {
  Eigen::Vector3d p_tip = Eigen::Vector3d::Zero();
  Eigen::Vector3d p_pivot = Eigen::Vector3d::Zero();
  double condition = std::numeric_limits<double>::infinity();
  Eigen::Matrix<double, 6, 6> normal_inverse = Eigen::Matrix<double, 6, 6>::Zero();
};

template <class IndexRange>
PivotSolve solve(std::span<const Pose> poses, const IndexRange& indices) {
  Eigen::Matrix3d sum_R = Eigen::Matrix3d::Zero();
  Eigen::Vector3d sum_t = Eigen::Vector3d::Zero();
  Eigen::Vector3d sum_Rt_t = Eigen::Vector3d::Zero();
  double n = 0.0;
  for (const std::size_t i : indices) {
    const Eigen::Matrix3d R = poses[i].rotation_matrix();
    sum_R += R;
    sum_t += poses[i].translation();
    sum_Rt_t += R.transpose() * poses[i].translation();
    n += 1.0;
  }
  Eigen::Matrix<double, 6, 6> N;
  N << n * Eigen::Matrix3d::Identity(), -sum_R.transpose(), -sum_R, n * Eigen::Matrix3d::Identity();
  Eigen::Matrix<double, 6, 1> rhs;
  rhs << -sum_Rt_t, sum_t;
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 6, 6>> eig(N);
  const auto& lambda = eig.eigenvalues();  // ascending
  PivotSolve out;
  if (lambda(0) <= 1e-12 * lambda(5)) return out;
  out.condition = std::sqrt(lambda(5) / lambda(0));  // condition number of A itself
  out.normal_inverse = eig.eigenvectors() * lambda.cwiseInverse().asDiagonal() * eig.eigenvectors().transpose();
  const Eigen::Matrix<double, 6, 1> x = out.normal_inverse * rhs;
  out.p_tip = x.head<3>();
  out.p_pivot = x.tail<3>();
  return out;
}

void residuals(std::span<const Pose> poses, const PivotSolve& s, std::vector<double>& out) {
  out.resize(poses.size());
  for (std::size_t i = 0; i < poses.size(); ++i) out[i] = (poses[i] * s.p_tip - s.p_pivot).norm();
}

/// Largest angle (deg) of a pose from the chordal mean rotation of the subset.
double rotation_spread_deg(std::span<const Pose> poses, std::span<const std::size_t> indices) {
  Eigen::Matrix3d sum = Eigen::Matrix3d::Zero();
  for (const std::size_t i : indices) sum += poses[i].rotation_matrix();
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(sum, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d mean = svd.matrixU() * svd.matrixV().transpose();
  if (mean.determinant() < 0.0) {
    Eigen::Matrix3d d = Eigen::Matrix3d::Identity();
    d(2, 2) = -1.0;
    mean = svd.matrixU() * d * svd.matrixV().transpose();
  }
  const Eigen::Quaterniond q_mean(mean);
  double spread = 0.0;
  for (const std::size_t i : indices) spread = std::max(spread, q_mean.angularDistance(poses[i].rotation()));
  return rad_to_deg(spread);
}

}  // namespace

std::string PivotReport::degeneracy() const {
  if (!std::isfinite(condition_number) || condition_number > max_condition) {
    return fmt::format("too little rotation: condition number {:.3g} exceeds {:.3g} (rotation spread {:.2f} deg); "
                       "pivot the tool further",
                       condition_number, max_condition, rotation_spread_deg);
  }
  if (rms_mm > max_rms_mm) {
    return fmt::format("tip residual RMS {:.3g} mm exceeds {:.3g} mm: the tip did not stay in one place", rms_mm,
                       max_rms_mm);
  }
  if (2 * rejected.size() >= pose_count) {
    return fmt::format("{} of {} poses rejected as outliers", rejected.size(), pose_count);
  }
  if (!p_tip_in_tool.allFinite() || !p_pivot_in_tracker.allFinite() || !std::isfinite(rms_mm)) {
    return "solution is not finite";
  }
  return {};
}

bool PivotReport::usable() const { return degeneracy().empty(); }

Result<PivotReport> calibrate_pivot(std::span<const Pose> poses, const PivotOptions& options) {
  const std::size_t n = poses.size();
  if (n < 3) return fail(ErrorCode::Degenerate, fmt::format("pivot calibration needs at least 3 poses, got {}", n));
  std::vector<std::size_t> all(n);
  for (std::size_t i = 0; i < n; ++i) all[i] = i;
  const PivotSolve plain = solve(poses, all);
  if (!std::isfinite(plain.condition)) {
    return fail(ErrorCode::Degenerate,
                fmt::format("too little rotation: the {} poses do not determine the tip (rotation spread {:.3g} deg)",
                            n, rotation_spread_deg(poses, all)));
  }

  std::vector<std::size_t> inliers = all;
  PivotSolve fit = plain;
  std::vector<double> res;
  residuals(poses, fit, res);
  if (options.robust) {
    std::vector<double> scratch;
    std::mt19937_64 rng(options.seed);
    double best_median = std::numeric_limits<double>::infinity();
    PivotSolve best;
    std::vector<double> trial_res;
    for (std::size_t trial = 0; trial < options.max_trials; ++trial) {
      const auto subset = detail::draw_distinct<3>(n, rng);
      const PivotSolve s = solve(poses, subset);
      if (!(s.condition < 1e3)) continue;  // too little rotation inside the subset
      residuals(poses, s, trial_res);
      const double med = detail::median(trial_res, scratch);
      if (med < best_median) {
        best_median = med;
        best = s;
      }
    }
    if (!std::isfinite(best_median)) {
      return fail(ErrorCode::Degenerate,
                  fmt::format("no 3-pose subset with enough rotation among {} poses in {} trials", n,
                              options.max_trials));
    }
    const auto threshold_for = [&](double sigma) {
      if (options.inlier_threshold_mm > 0.0) return options.inlier_threshold_mm;
      return std::max(options.min_threshold_mm, options.cutoff_sigma * sigma);
    };
    residuals(poses, best, res);
    double threshold = threshold_for(detail::sigma_from_median_norm(best_median, n, 6));
    inliers.clear();
    for (int iteration = 0; iteration < 20; ++iteration) {
      std::vector<std::size_t> next;
      for (std::size_t i = 0; i < n; ++i)
        if (res[i] <= threshold) next.push_back(i);
      if (next == inliers) break;
      if (next.size() < 3) {
        return fail(ErrorCode::Degenerate,
                    fmt::format("only {} of {} poses within the inlier threshold {:.3g} mm", next.size(), n, threshold));
      }
      inliers = std::move(next);
      fit = solve(poses, inliers);
      if (!std::isfinite(fit.condition)) {
        return fail(ErrorCode::Degenerate,
                    fmt::format("too little rotation among the {} inlier poses", inliers.size()));
      }
      residuals(poses, fit, res);
      double sum_sq = 0.0;
      for (const std::size_t i : inliers) sum_sq += res[i] * res[i];
      threshold = threshold_for(
          detail::sigma_from_rms_norm(std::sqrt(sum_sq / static_cast<double>(inliers.size())), inliers.size(), 6));
    }
  }

  PivotReport report;
  report.p_tip_in_tool = fit.p_tip;
  report.p_pivot_in_tracker = fit.p_pivot;
  report.pose_count = n;
  report.condition_number = fit.condition;
  report.max_condition = options.max_condition;
  report.max_rms_mm = options.max_rms_mm;
  report.rotation_spread_deg = rotation_spread_deg(poses, inliers);
  double sum_sq = 0.0;
  for (const std::size_t i : inliers) {
    sum_sq += res[i] * res[i];
    report.max_mm = std::max(report.max_mm, res[i]);
  }
  report.rms_mm = std::sqrt(sum_sq / static_cast<double>(inliers.size()));
  const double dof = 3.0 * static_cast<double>(inliers.size()) - 6.0;
  const double sigma2 = dof > 0.0 ? sum_sq / dof : 0.0;
  report.tip_sd_mm = (sigma2 * fit.normal_inverse.diagonal().head<3>()).cwiseSqrt();
  for (std::size_t i = 0, k = 0; i < n; ++i) {
    if (k < inliers.size() && inliers[k] == i) {
      ++k;
    } else {
      report.rejected.push_back(i);
    }
  }
  report.residuals_mm = std::move(res);
  return report;
}

}  // namespace hybridtrack::registration
