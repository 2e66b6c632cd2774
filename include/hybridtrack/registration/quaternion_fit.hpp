#pragma once
/// Allocation-free weighted rigid fit for the real-time path: Horn's unit quaternion (1987)
/// with its eigenvalue found as in Theobald's QCP (2005). The same answer as
/// `register_points` with weights, without an iterative SVD or a heap allocation.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <optional>
#include <span>

#include "hybridtrack/core/pose.hpp"

namespace hybridtrack::registration {

/// The proper rotation R minimising sum_i w_i |b_i - R a_i|^2, given the weighted
/// cross-covariance H = sum_i w_i a_i b_i^T of centred points and an upper bound `e0` of the
/// answer's sum_i w_i b_i . R a_i (e.g. (sum w |a|^2 + sum w |b|^2) / 2). Horn's quaternion
/// is the eigenvector of the largest eigenvalue of the symmetric traceless 4x4 matrix N(H);
/// the eigenvalue is the largest root of N's characteristic polynomial, found by Newton's
/// method from `e0` (which approaches it from above without overshooting), and the
/// eigenvector is the largest column of the adjugate of N - x I. Also right for three points
/// (rank-2 H). Needs a non-collinear layout (a simple largest eigenvalue).
[[nodiscard]] Eigen::Quaterniond best_rotation(const Eigen::Matrix3d& H, double e0);

/// T_frame_body minimising sum_i w_i |x_i - T p_i|^2 over the points with w_i > 0 (body
/// points `p_body`, measured points `x_frame`, same length). Empty when fewer than three
/// points have weight or when they are collinear (second spread below 1e-6 of the first).
[[nodiscard]] std::optional<Pose> fit_rigid_weighted(std::span<const Eigen::Vector3d> p_body,
                                                     std::span<const Eigen::Vector3d> x_frame,
                                                     std::span<const double> weights);

}  // namespace hybridtrack::registration
