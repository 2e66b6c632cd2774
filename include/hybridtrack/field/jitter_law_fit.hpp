#pragma once
/// The EM tracker's jitter law (`EmJitterLaw`, sigma(r) = max(floor, sigma_ref (r / r_ref)^k))
/// fitted to still periods of a calibration recording: per dwell the per-axis standard
/// deviation of the sensor's position and its range from the emitter. A log-log least-squares
/// line gives sigma_ref at the median range and the exponent k when the ranges span enough
/// (a factor `min_range_ratio`, and `min_dwells_for_exponent` dwells); otherwise only sigma_ref
/// is fitted and k keeps the physical default 4 (a DC dipole field falls as r^-3).
/// Hand tremor moves the optical marker too, so the caller passes each dwell's EM spread with
/// the optical spread removed in quadrature (sqrt(em^2 - opt^2)).

#include <cstddef>
#include <span>
#include <string>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/field/calibration.hpp"

namespace hybridtrack::field {

struct JitterFitOptions {
  double min_range_ratio = 1.5;           ///< max/min range needed to fit the exponent
  std::size_t min_dwells_for_exponent = 8;
  double max_exponent = 6.0;              ///< the fitted exponent is clamped to [0, max_exponent]
};

/// The fitted law and how it was found.
struct JitterFitReport {
  EmJitterLaw law;              ///< `measured` true when sigma_ref was fitted
  bool exponent_fitted = false;  ///< false: k is the default
  std::size_t dwells = 0;        ///< dwells used (finite, positive spread and range)
  double range_min_mm = 0.0, range_max_mm = 0.0;
  double log_residual_sd = 0.0;  ///< sd of the log residuals of the fit (1: a factor e)
  [[nodiscard]] bool usable() const { return law.measured; }
};

/// Fits the law to per-dwell ranges (mm), position spreads (mm, per axis) and orientation
/// spreads (deg, RMS angle; may be empty). Fails when the spans differ in length; a report
/// that is not usable when fewer than two dwells have a finite positive spread.
[[nodiscard]] Result<JitterFitReport> fit_em_jitter_law(std::span<const double> range_mm,
                                                        std::span<const double> sd_mm,
                                                        std::span<const double> rotation_sd_deg,
                                                        const JitterFitOptions& options = {});

}  // namespace hybridtrack::field
