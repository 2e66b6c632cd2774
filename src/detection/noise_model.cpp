#include "hybridtrack/detection/noise_model.hpp"

#include <fmt/format.h>

#include <utility>

namespace hybridtrack::detection {

Result<void> validate(const NoiseModel& noise) {
  const std::pair<const char*, double> positives[] = {
      {"sigma_ref_mm", noise.sigma_ref_mm},
      {"range_ref_mm", noise.range_ref_mm},
      {"sigma_floor_mm", noise.sigma_floor_mm},
      {"orientation_sigma_ref_deg", noise.orientation_sigma_ref_deg},
  };
  for (const auto& [field, value] : positives) {
    if (!std::isfinite(value) || value <= 0.0) {
      return fail(ErrorCode::InvalidArgument, fmt::format("noise.{} {} is not finite and > 0", field, value));
    }
  }
  const std::pair<const char*, double> exponents[] = {{"exponent", noise.exponent},
                                                      {"orientation_exponent", noise.orientation_exponent}};
  for (const auto& [field, value] : exponents) {
    if (!std::isfinite(value) || value < 0.0) {
      return fail(ErrorCode::InvalidArgument, fmt::format("noise.{} {} is not finite and >= 0", field, value));
    }
  }
  return {};
}

Result<void> validate(const ThresholdPolicy& policy) {
  if (!std::isfinite(policy.fixed) || policy.fixed < 0.0) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("threshold.fixed {} is not a finite value >= 0 (0: use the false-alarm rate)",
                            policy.fixed));
  }
  if (!(policy.false_alarm_rate > 0.0 && policy.false_alarm_rate < 1.0)) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("threshold.false_alarm_rate {} is outside (0, 1)", policy.false_alarm_rate));
  }
  return {};
}

}  // namespace hybridtrack::detection
