#pragma once
/// Outlier-resistant paired-point registration: least median of squares (Rousseeuw 1984)
/// over minimal 3-pair subsets, then a refit by `register_points` on the inliers,
/// repeated until the inlier set is stable.

#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include "hybridtrack/registration/point_registration.hpp"

namespace hybridtrack::registration {

/// Options of `register_points_robust`.
struct RobustRegistrationOptions {
  /// Minimal subsets tried; all of them when C(n, 3) is not larger.
  std::size_t max_trials = 500;
  /// Seed of the subset sampler: the same seed gives the same answer.
  std::uint64_t seed = 1;
  /// Fixed inlier threshold on the residual norm (mm); 0 derives it from the data as
  /// `cutoff_sigma` times the robust per-axis noise sigma.
  double inlier_threshold_mm = 0.0;
  /// Residual norms above this many sigma are outliers (4.03: chi(3) at 99.9 %).
  double cutoff_sigma = 4.0331;
  /// The derived threshold never falls below this (mm), so noise-free data keep all
  /// their inliers.
  double min_threshold_mm = 1e-6;
  /// Passed to each fit (weights are not used by the robust variant).
  double min_relative_spread = 1e-6;
};

/// A robust registration: the refit on the inliers plus what was rejected.
struct [[nodiscard]] RobustRegistrationReport {
  RegistrationReport fit;                  ///< refit on the inliers (its residuals are the inliers')
  std::vector<double> residuals_mm;        ///< residual of every pair under `fit`
  std::vector<std::size_t> rejected;       ///< indices of the pairs taken as outliers, ascending
  double inlier_threshold_mm = 0.0;        ///< threshold used for the final inlier set
  double robust_sigma_mm = 0.0;            ///< per-axis noise sigma estimated from the inliers
  std::size_t trials = 0;                  ///< minimal subsets evaluated

  /// The refit is usable and at least half the pairs are inliers.
  [[nodiscard]] bool usable() const;
};

/// Registers `moving` onto `fixed` while rejecting outlier pairs (fewer than half of
/// them). Fails on the same input errors as `register_points`, or when no
/// non-degenerate subset exists.
[[nodiscard]] Result<RobustRegistrationReport> register_points_robust(
    std::span<const Eigen::Vector3d> moving, std::span<const Eigen::Vector3d> fixed,
    const RobustRegistrationOptions& options = {});

}  // namespace hybridtrack::registration
