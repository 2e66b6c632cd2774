#pragma once
/// The EM tracker's jitter as a function of range, and thresholds derived from it for a
/// chosen false-alarm rate (instead of fixed millimetres, which the paper used).
/// A DC dipole field falls as r^-3, so for a fixed field noise the position noise of the
/// solved pose grows about as r^4 (the simulator models exactly this,
/// `EmDeviceSpec::position_noise_mm` at `noise_range_mm`).

#include <cmath>

#include "hybridtrack/core/error.hpp"

namespace hybridtrack::detection {

/// x^k, exact and fast for the small integer exponents the models use (2, 3, 4).
[[nodiscard]] inline double range_power(double x, double k) {
  if (k == 4.0) {
    const double x2 = x * x;
    return x2 * x2;
  }
  if (k == 3.0) return x * x * x;
  if (k == 2.0) return x * x;
  return std::pow(x, k);
}

/// Per-axis standard deviation of one EM reading, sigma(r) = max(floor, sigma_ref (r / r_ref)^k).
struct NoiseModel {
  double sigma_ref_mm = 0.5 / 1.7320508075688772;  ///< per-axis sigma at `range_ref_mm` (0.5 mm RMS 3-D)
  double range_ref_mm = 305.0;                     ///< range where `sigma_ref_mm` holds (mm)
  double exponent = 4.0;                           ///< k
  double sigma_floor_mm = 0.02;                    ///< lower bound (quantisation, mm)
  double orientation_sigma_ref_deg = 0.1;          ///< per-axis orientation sigma at `range_ref_mm` (deg)
  double orientation_exponent = 3.0;               ///< orientation noise grows as r^3

  /// Per-axis position sigma (mm) at `range_mm`; the floor for a NaN or non-positive range.
  [[nodiscard]] double sigma_mm(double range_mm) const {
    if (!(range_mm > 0.0)) return sigma_floor_mm;
    return std::fmax(sigma_floor_mm, sigma_ref_mm * range_power(range_mm / range_ref_mm, exponent));
  }
  /// Per-axis orientation sigma (deg) at `range_mm`.
  [[nodiscard]] double orientation_sigma_deg(double range_mm) const {
    if (!(range_mm > 0.0)) return orientation_sigma_ref_deg;
    return orientation_sigma_ref_deg * range_power(range_mm / range_ref_mm, orientation_exponent);
  }
};

/// How a detector turns its statistic into a decision.
struct ThresholdPolicy {
  /// > 0: a fixed threshold in the statistic's unit (mm or deg), as the paper's 0.5-2.0 mm.
  /// 0: derived from the noise model so that a distortion-free reading fires with
  /// probability `false_alarm_rate`.
  double fixed = 0.0;
  double false_alarm_rate = 0.01;  ///< per sample and detector, in (0, 1)
};

/// Checks a noise model: sigma_ref_mm, range_ref_mm, sigma_floor_mm and
/// orientation_sigma_ref_deg finite and > 0, the exponents finite and >= 0. The message
/// names the field and its value ("noise.sigma_ref_mm 0 is not finite and > 0").
[[nodiscard]] Result<void> validate(const NoiseModel& noise);

/// Checks a threshold policy: fixed finite and >= 0, false_alarm_rate in (0, 1) (also in
/// fixed mode: detectors with several parts split it). The message names the field.
[[nodiscard]] Result<void> validate(const ThresholdPolicy& policy);

}  // namespace hybridtrack::detection
