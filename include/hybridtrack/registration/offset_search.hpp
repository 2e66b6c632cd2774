#pragma once
/// Tool calibration of the paper (section 2.2): the offset vector between the optical marker (the
/// paper's reference LED, with the OTS orientation) and the EM sensor, from optical marker poses
/// T_opt_marker,i and EM sensor positions p_em,i under a known or estimated registration T_opt_em.
/// The offset o = p_sensor_in_marker minimises
///   f(o) = sum_i |T_opt_marker,i * o - T_opt_em * p_em,i|^2                      (mm^2).
/// The paper found o by a Monte-Carlo optimisation (`search_offset_monte_carlo`, the baseline);
/// f is a quadratic with Hessian 2 sum_i R_i^T R_i = 2 N I, so its exact minimiser is the mean
/// o* = (1/N) sum_i R_i^T (T_opt_em p_em,i - t_i) (`solve_offset_least_squares`, for comparison).

#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/core/pose.hpp"

namespace hybridtrack::registration {

/// Options of `search_offset_monte_carlo`. Schedule: `rounds` rounds of `evaluations / rounds` candidates
/// each (the remainder goes to the first round, whose share
/// also pays for evaluating the initial offset). Round k samples uniformly in the axis-aligned cube of
/// half-width h_k = `initial_half_width_mm` * `shrink`^k centred on the best offset so far (the
/// `initial_offset_mm` for k = 0) and keeps the best of those candidates and the previous best.
/// With the defaults (20000 evaluations, 25 rounds of 800, h_0 = 50 mm, shrink 0.6) the last cube has
/// half-width 50 * 0.6^24 = 2.4e-4 mm; the documented tolerance is |o - o*| <= sqrt(3) h_last
/// (`final_half_width_mm` in the report) provided o* lies inside the first cube.
struct OffsetSearchOptions {
  Eigen::Vector3d initial_offset_mm = Eigen::Vector3d::Zero();  ///< centre of the first cube, marker frame (mm)
  double initial_half_width_mm = 50.0;                          ///< half-width of the first cube (mm), > 0
  double shrink = 0.6;                                          ///< cube shrink per round, in (0, 1)
  std::size_t evaluations = 20000;                              ///< fixed budget of cost evaluations, >= rounds
  std::size_t rounds = 25;                                      ///< rounds of the schedule, >= 1
  std::uint64_t seed = 1;  ///< seed of the sampler (std::mt19937_64): same seed, same result
  /// A round whose best candidate lies within this fraction of the cube's half-width from a face marks
  /// `reached_box_edge`: the minimum may lie outside the cube and the search may have been stranded.
  double edge_fraction = 0.02;
};

/// The result of an offset calibration. Check `usable()` before using it.
struct [[nodiscard]] OffsetSearchReport {
  Eigen::Vector3d p_sensor_in_marker = Eigen::Vector3d::Zero();  ///< the offset o, marker frame (mm)
  double rms_mm = 0.0;               ///< RMS of |T_opt_marker,i o - T_opt_em p_em,i| over the poses (mm)
  double max_mm = 0.0;               ///< largest of those residuals (mm)
  std::vector<double> residuals_mm;  ///< per pose (mm)
  std::size_t pose_count = 0;        ///< poses used
  std::size_t evaluations = 0;       ///< cost evaluations used (0 for least squares)
  double final_half_width_mm = 0.0;  ///< half-width of the last cube (mm); 0 for least squares
  bool reached_box_edge = false;     ///< some round's best lay at its cube's face (see options)

  /// Says why the report is not usable, empty when it is.
  [[nodiscard]] std::string degeneracy() const;
  /// Finite, and the search never ran into a face of its cube.
  [[nodiscard]] bool usable() const;
};

/// The paper's Monte-Carlo offset search (baseline), schedule in `OffsetSearchOptions`. Inputs: marker
/// poses T_opt_marker,i and EM sensor positions p_em,i (mm, EM frame), paired by index, and the
/// registration T_opt_em. Fails (InvalidArgument) on mismatched or empty inputs, a non-finite position
/// or initial offset, a half-width <= 0, a shrink outside (0, 1), or a budget smaller than the rounds.
[[nodiscard]] Result<OffsetSearchReport> search_offset_monte_carlo(std::span<const Pose> T_opt_marker,
                                                                   std::span<const Eigen::Vector3d> p_em,
                                                                   const Pose& T_opt_em,
                                                                   const OffsetSearchOptions& options = {});

/// The closed-form least-squares offset o* = (1/N) sum_i R_i^T (T_opt_em p_em,i - t_i) (mm, marker
/// frame) of the same problem. Always determined for N >= 1 (the Hessian is 2 N I); the residuals say
/// something only for N >= 2. Fails on mismatched or empty inputs or a non-finite position.
[[nodiscard]] Result<OffsetSearchReport> solve_offset_least_squares(std::span<const Pose> T_opt_marker,
                                                                    std::span<const Eigen::Vector3d> p_em,
                                                                    const Pose& T_opt_em);

}  // namespace hybridtrack::registration
