#pragma once
/// The static correction's local error: how far a corrected reading may still be off at
/// each place of the calibrated volume, from the calibration's own cross-validation. Near
/// close steel the held-out residuals are larger, and so is the error a corrected reading
/// carries there; where the field is smooth they are small. One global figure (the held-out
/// p95) either starves the smooth regions or trusts the rough ones.
///
/// Construction. Space (EM frame) is cut into cubes of `cell_mm` over the samples' bounding
/// box. A cube's value is the `quantile` (nearest rank) of the held-out errors of the
/// samples within `radius_mm` of its centre; with fewer than `min_samples` there, of those
/// within twice the radius; with fewer still, the quantile of all samples (the global
/// figure), but never less than the largest error it does have nearby. Lookup: the value of
/// the cube holding the point (clamped to the box: a reading outside it is out of the
/// calibrated volume anyway). Allocation-free lookup.

#include <array>
#include <cstddef>
#include <vector>

#include <Eigen/Core>

#include "hybridtrack/core/error.hpp"

namespace hybridtrack::field {

/// Settings of `build_local_error_map` (lengths mm).
struct LocalErrorMapOptions {
  double cell_mm = 50.0;     ///< cube edge; the blocked cross-validation's cube size suits it
  double radius_mm = 50.0;   ///< samples this near a cube's centre make its value
  std::size_t min_samples = 8;  ///< fewer than this: look twice as far, then take the global figure
  double quantile = 0.95;    ///< of the held-out errors, in (0, 1]
};

/// Local held-out error of a field model on a grid of cubes (see the file comment).
struct LocalErrorMap {
  Eigen::Vector3d origin_em_mm = Eigen::Vector3d::Zero();  ///< corner of cube (0, 0, 0), EM frame (mm)
  double cell_mm = 0.0;                                    ///< cube edge (mm); 0: empty map
  std::array<int, 3> cells{0, 0, 0};                       ///< cubes along x, y, z
  double quantile = 0.95;                                  ///< the quantile each value is
  double global_mm = 0.0;  ///< the same quantile over all samples (mm)
  std::vector<double> error_mm;  ///< per cube, x fastest (mm, >= 0)

  /// No map (a calibration without a model, or from a file that has none).
  [[nodiscard]] bool empty() const { return error_mm.empty(); }
  /// The local error at `p_em_mm` (EM frame, mm); NaN for an empty map.
  [[nodiscard]] double at(const Eigen::Vector3d& p_em_mm) const;
  /// Smallest value of any cube (mm); NaN for an empty map.
  [[nodiscard]] double min_mm() const;
  /// Largest value of any cube (mm); NaN for an empty map.
  [[nodiscard]] double max_mm() const;
};

/// Checks a map's shape and values (as read from a file); the message names the field.
[[nodiscard]] Result<void> validate(const LocalErrorMap& map);

/// The map of held-out errors `held_out_mm` (mm, >= 0) of samples measured at `p_em_mm`
/// (EM frame, same length, at least one). Fails naming a length mismatch, a negative or
/// non-finite error or option.
[[nodiscard]] Result<LocalErrorMap> build_local_error_map(const std::vector<Eigen::Vector3d>& p_em_mm,
                                                          const std::vector<double>& held_out_mm,
                                                          const LocalErrorMapOptions& options = {});

}  // namespace hybridtrack::field
