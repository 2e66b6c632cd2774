#pragma once
/// What the tracker serves: one tool's pose in the reference frame with where it came from,
/// whether to trust it, and how wrong it may be. Only `Ok` may be shown as valid. Fixed size.

#include <cstdint>
#include <limits>

#include "hybridtrack/core/pose.hpp"
#include "hybridtrack/core/sample.hpp"
#include "hybridtrack/core/tracking_status.hpp"

namespace hybridtrack::fusion {

/// One served pose of one tool. Default-constructed it is `Invalid`, from no source.
struct ToolPose {
  std::uint32_t tool = 0;  ///< tool index in the session
  double t_s = 0.0;        ///< time the pose was served for (host clock, s)
  Pose T_ref_tool;         ///< tool frame into the reference frame (mm); meaningful unless Missing/Invalid
  Source source = Source::None;
  TrackingStatus status = TrackingStatus::Invalid;
  /// Bound on the error of the tool origin's position (mm); +inf when unknown.
  double error_bound_mm = std::numeric_limits<double>::infinity();
  /// t_s minus the time of the measurement the pose comes from (s); +inf without one.
  double age_s = std::numeric_limits<double>::infinity();
};

}  // namespace hybridtrack::fusion
