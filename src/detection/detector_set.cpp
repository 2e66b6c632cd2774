#include "hybridtrack/detection/detector_set.hpp"

#include <fmt/format.h>

#include <memory>
#include <utility>
#include <vector>

#include "hybridtrack/detection/device_quality_detector.hpp"
#include "hybridtrack/detection/optical_cross_check_detector.hpp"
#include "hybridtrack/detection/pair_distance_detector.hpp"
#include "hybridtrack/detection/shape_detector.hpp"
#include "hybridtrack/detection/temporal_detector.hpp"

namespace hybridtrack::detection {
namespace {

/// Detector k for `body`, upcast (the factories return their own types).
Result<std::unique_ptr<Detector>> make_one(std::size_t k, const RigidBody& body, const DetectorSetOptions& o) {
  ThresholdPolicy policy;
  policy.fixed = o.fixed_threshold_mm;
  policy.false_alarm_rate = o.false_alarm_rate[k];
  const auto up = [](auto made) -> Result<std::unique_ptr<Detector>> {
    if (!made) return std::unexpected(made.error());
    return std::unique_ptr<Detector>(std::move(*made));
  };
  switch (k) {
    case 0: {
      PairDistanceOptions po;
      po.threshold = policy;
      po.noise = o.noise;
      return up(PairDistanceDetector::create(body, po));
    }
    case 1: {
      ShapeOptions so;
      so.threshold = policy;
      so.noise = o.noise;
      return up(ShapeDetector::create(body, so));
    }
    case 2: {
      OpticalCrossCheckOptions co;
      co.threshold = policy;
      co.noise = o.noise;
      co.optical_sigma_mm = o.optical_sigma_mm;
      co.calibration_residual_mm = o.calibration_residual_mm;
      co.smoothing = o.cross_check_smoothing;
      return up(OpticalCrossCheckDetector::create(body, co));
    }
    case 3:
      return up(DeviceQualityDetector::create(o.quality_threshold));
    default: {
      TemporalOptions to;
      to.threshold = policy;
      to.noise = o.noise;
      return up(TemporalDetector::create(body, to));
    }
  }
}

}  // namespace

std::size_t detector_index(std::string_view name) {
  for (std::size_t k = 0; k < kDetectorCount; ++k)
    if (kDetectorNames[k] == name) return k;
  return kDetectorCount;
}

Result<CombinedDetector> make_detector_set(const RigidBody& body, const DetectorSetOptions& options) {
  std::vector<std::unique_ptr<Detector>> detectors;
  for (std::size_t k = 0; k < kDetectorCount; ++k) {
    if (!(options.detectors & (1u << k))) continue;
    auto made = make_one(k, body, options);
    if (!made) return std::unexpected(made.error().with_context(fmt::format("{} on {}", kDetectorNames[k], body.name)));
    detectors.push_back(std::move(*made));
  }
  if (detectors.empty()) {
    return fail(ErrorCode::InvalidArgument, fmt::format("no chosen detector applies to {}", body.name));
  }
  return CombinedDetector::create(std::move(detectors));
}

}  // namespace hybridtrack::detection
