#pragma once
/// The value that crosses module boundaries: one pose of one sensor or tool, with its
/// status, source, times and error estimate. Fixed size, no heap: safe on hot paths.

#include <cstdint>
#include <limits>
#include <string_view>

#include "hybridtrack/core/pose.hpp"
#include "hybridtrack/core/tracking_status.hpp"

namespace hybridtrack {

/// Which kind of measurement produced a pose.
enum class Source : std::uint8_t {
  None = 0,  ///< no measurement (the zero value)
  Optical,   ///< the optical tracker (OTS)
  Em,        ///< the electromagnetic tracker (EMTS)
  Fused,     ///< an estimate combining both
};

/// Lower-case name ("none", "optical", "em", "fused").
[[nodiscard]] std::string_view to_string(Source source) noexcept;

/// Times of one measurement (s). `device_s` is the device's own clock (or the host's
/// when the device has none); `host_s` is when the host received it, on a monotonic
/// clock shared by all devices of one session.
struct Timestamps {
  double device_s = 0.0;
  double host_s = 0.0;
};

/// One pose of one sensor or tool. Default-constructed it is `Invalid`, from no source.
struct Sample {
  std::uint32_t device_id = 0;      ///< which device produced it (index in the session)
  std::uint32_t sensor_id = 0;      ///< sensor, port or tool handle on that device
  Source source = Source::None;     ///< what kind of device
  TrackingStatus status = TrackingStatus::Invalid;
  Pose pose;                        ///< T_device_sensor: sensor frame into the device frame (mm)
  Timestamps time;
  /// Estimated error of `pose.translation()` (mm, RMS); +Inf when unknown.
  double error_mm = std::numeric_limits<double>::infinity();
  /// The device's own quality figure when it gives one (e.g. Aurora's error value);
  /// NaN when it does not.
  double device_quality = std::numeric_limits<double>::quiet_NaN();
};

}  // namespace hybridtrack
