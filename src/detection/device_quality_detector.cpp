#include "hybridtrack/detection/device_quality_detector.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>
#include <vector>

namespace hybridtrack::detection {

Result<std::unique_ptr<DeviceQualityDetector>> DeviceQualityDetector::create(double threshold) {
  if (!std::isfinite(threshold)) {
    return fail(ErrorCode::InvalidArgument, fmt::format("device-quality threshold {} must be finite", threshold));
  }
  return std::unique_ptr<DeviceQualityDetector>(new DeviceQualityDetector(threshold));
}

Result<double> DeviceQualityDetector::learn_threshold(std::span<const double> distortion_free_quality,
                                                      double false_alarm_rate) {
  const double alpha = false_alarm_rate;
  if (!(alpha > 0.0 && alpha < 1.0)) {
    return fail(ErrorCode::InvalidArgument, fmt::format("false_alarm_rate {} is outside (0, 1)", alpha));
  }
  const std::size_t n = distortion_free_quality.size();
  // 10 / alpha, robust to rounding (10 / 0.01 must give 1000, not 1001).
  const auto needed = static_cast<std::size_t>(std::ceil(10.0 / alpha * (1.0 - 1e-12)));
  if (n < needed) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("{} distortion-free samples are too few for false_alarm_rate {}: need at least {} "
                            "(10 / rate)",
                            n, alpha, needed));
  }
  for (std::size_t i = 0; i < n; ++i) {
    if (!std::isfinite(distortion_free_quality[i])) {
      return fail(ErrorCode::InvalidArgument,
                  fmt::format("distortion-free sample {} is {}; all must be finite", i, distortion_free_quality[i]));
    }
  }
  // Nearest rank: k = ceil((1 - alpha) n) = n - floor(alpha n), at most alpha n samples above.
  const auto above = static_cast<std::size_t>(std::floor(alpha * static_cast<double>(n) * (1.0 + 1e-12)));
  const std::size_t k = n - above;  // 1-based rank, >= 1 since above <= alpha n < n
  std::vector<double> sorted(distortion_free_quality.begin(), distortion_free_quality.end());
  const auto kth = sorted.begin() + static_cast<std::ptrdiff_t>(k - 1);
  std::nth_element(sorted.begin(), kth, sorted.end());
  return *kth;
}

Decision DeviceQualityDetector::evaluate(const BodySnapshot& snapshot) {
  Decision d;
  double largest = -std::numeric_limits<double>::infinity();
  bool any = false;
  for (const SensorReading& r : snapshot.sensors) {
    if (!r.valid || !std::isfinite(r.device_quality)) continue;
    largest = std::fmax(largest, r.device_quality);
    any = true;
  }
  if (!any) return d;
  d.evaluated = true;
  d.statistic = largest;
  d.threshold = threshold_;
  d.distorted = largest > threshold_;
  return d;
}

}  // namespace hybridtrack::detection
