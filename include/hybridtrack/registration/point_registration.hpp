#pragma once
/// Paired-point rigid registration: the paper's eq. (1), p_fixed = R p_moving + T, solved
/// in closed form by SVD (Arun 1987 / Horn 1987) with Umeyama's (1991) correction, so
/// the result is never a reflection. Optional weights and scale.

#include <cstddef>
#include <span>
#include <vector>

#include <Eigen/Core>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/core/pose.hpp"

namespace hybridtrack::registration {

/// Options of `register_points`.
struct RegistrationOptions {
  /// Per-pair weights (>= 0, not all zero); empty means all 1.
  std::span<const double> weights;
  /// Also estimate an isotropic scale (a similarity, Umeyama 1991). For diagnostics:
  /// the rigid `T_fixed_moving` is still reported with the scale separated out.
  bool estimate_scale = false;
  /// Point sets whose second singular value is below this fraction of the first
  /// (after centring) are refused as collinear.
  double min_relative_spread = 1e-6;
};

/// The result of a paired-point registration. Check `usable()` before using it.
struct [[nodiscard]] RegistrationReport {
  Pose T_fixed_moving;               ///< maps moving points into the fixed frame
  double scale = 1.0;                ///< similarity scale (1 unless estimated)
  double fre_rms_mm = 0.0;           ///< fiducial registration error, RMS over the pairs
  double max_residual_mm = 0.0;      ///< largest per-pair residual
  std::vector<double> residuals_mm;  ///< |fixed_i - s R moving_i - t| per pair
  Eigen::Vector3d singular_values_moving = Eigen::Vector3d::Zero();  ///< of centred moving points (mm)
  /// The unconstrained SVD solution was a reflection and was corrected. Routine for 3 or
  /// coplanar points (both solutions fit equally); a sign of mirrored data otherwise.
  bool reflection_corrected = false;
  std::size_t pair_count = 0;
  Eigen::Vector3d centroid_moving = Eigen::Vector3d::Zero();        ///< mm, moving frame
  Eigen::Matrix3d principal_axes_moving = Eigen::Matrix3d::Identity();  ///< columns, moving frame
  /// RMS distance of the fiducials from each principal axis (mm): f_k of FWM 1998.
  Eigen::Vector3d rms_distance_to_axes_mm = Eigen::Vector3d::Zero();

  /// FLE (RMS, 3-D, mm) estimated from FRE: FLE^2 ~ FRE^2 N / (N - 2). NaN when N <= 2.
  [[nodiscard]] double estimated_fle_rms_mm() const;

  /// Predicted target registration error (RMS, mm) at a point of the moving frame for a
  /// given fiducial localisation error (RMS, 3-D, mm), Fitzpatrick, West & Maurer 1998:
  /// TRE^2(r) = FLE^2 / N * (1 + 1/3 sum_k d_k^2 / f_k^2).
  [[nodiscard]] double predicted_tre_mm(const Eigen::Vector3d& p_target_in_moving,
                                        double fle_rms_mm) const;

  /// True when the solution is determined (>= 3 pairs, not collinear) and finite.
  [[nodiscard]] bool usable() const;
};

/// Registers `moving` onto `fixed` (same length, paired by index, mm). Fails with a
/// message naming the values on: fewer than 3 pairs, mismatched counts or weights, NaN or
/// Inf, negative or all-zero weights, coincident or collinear points (with the singular
/// values).
[[nodiscard]] Result<RegistrationReport> register_points(std::span<const Eigen::Vector3d> moving,
                                                         std::span<const Eigen::Vector3d> fixed,
                                                         const RegistrationOptions& options = {});

/// Per-pair residuals |fixed_i - T moving_i| (mm) for a given transform and scale.
[[nodiscard]] std::vector<double> registration_residuals(std::span<const Eigen::Vector3d> moving,
                                                         std::span<const Eigen::Vector3d> fixed,
                                                         const Pose& T_fixed_moving, double scale = 1.0);

}  // namespace hybridtrack::registration
