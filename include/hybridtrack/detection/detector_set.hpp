#pragma once
/// The detectors hybridtrack knows, by name, and one factory that builds a chosen set of
/// them for a body as a `CombinedDetector` (used by the detection experiment and by
/// `detect --in`).

#include <array>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <string_view>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/detection/body_snapshot.hpp"
#include "hybridtrack/detection/combined_detector.hpp"
#include "hybridtrack/detection/noise_model.hpp"

namespace hybridtrack::detection {

/// The detectors, in this order: bit k of a detector mask is detector k.
inline constexpr std::array<std::string_view, 5> kDetectorNames = {"pair-distance", "shape", "optical-cross-check",
                                                                   "device-quality", "temporal"};
inline constexpr std::size_t kDetectorCount = kDetectorNames.size();

/// Index of a detector name in `kDetectorNames`; kDetectorCount when unknown.
[[nodiscard]] std::size_t detector_index(std::string_view name);

/// Settings of `make_detector_set`.
struct DetectorSetOptions {
  std::uint32_t detectors = 0;  ///< bit k: build detector k of `kDetectorNames`
  /// > 0: every mm detector uses this fixed threshold (mm). 0: noise-model thresholds.
  double fixed_threshold_mm = 0.0;
  /// Per detector (by `kDetectorNames` index): its false-alarm rate in noise-model mode.
  std::array<double, kDetectorCount> false_alarm_rate{0.01, 0.01, 0.01, 0.01, 0.01};
  NoiseModel noise;                      ///< EM jitter against range
  double optical_sigma_mm = 0.1;         ///< cross-check: per-axis optical error at the sensors (mm)
  double calibration_residual_mm = 0.0;  ///< cross-check: bias allowance (mm)
  double cross_check_smoothing = 1.0;    ///< cross-check: smoothed part's weight; 1: off
  double quality_threshold = std::numeric_limits<double>::quiet_NaN();  ///< device-quality threshold
};

/// The chosen detectors for `body`, in `kDetectorNames` order, as one combination (its
/// detector k is the k-th chosen one). Fails on an empty choice, and with the detector's
/// own error prefixed "<name> on <body>" when one cannot be built for this body.
[[nodiscard]] Result<CombinedDetector> make_detector_set(const RigidBody& body, const DetectorSetOptions& options);

}  // namespace hybridtrack::detection
