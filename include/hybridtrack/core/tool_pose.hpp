#pragma once
/// What the tracker serves: one tool's pose in the reference frame with where it came from,
/// whether to trust it, and how wrong it may be. Only `Ok` may be shown as valid. Fixed size.
/// Made by `fusion`, consumed by the server (`igtl`) and the recorder (`io`), so it lives in core.

#include <cstdint>
#include <limits>

#include "hybridtrack/core/pose.hpp"
#include "hybridtrack/core/sample.hpp"
#include "hybridtrack/core/tracking_status.hpp"

namespace hybridtrack {

/// Warnings a served pose carries (bits of `ToolPose::flags`), whatever its status.
enum ToolPoseFlag : std::uint32_t {
  kFlagOccluded = 1u << 0,           ///< the tool has LEDs but the optical tracker has no current pose of it
  kFlagEmDistorted = 1u << 1,        ///< the newest EM pose was flagged by a distortion detector
  kFlagEmOutOfVolume = 1u << 2,      ///< the newest EM pose is outside the calibrated volume
  kFlagRegistrationDrift = 1u << 3,  ///< the EM-optical residual changed suddenly: registration may be broken
  kFlagHandOver = 1u << 4,           ///< a source change is being smoothed out (included in the bound)
  /// Another tool saw the EM field change (detectors flagged its EM on at least half its
  /// recent cycles, or its bias jumped) after this tool's bias was last checked by the
  /// optics, or less than the bias's settling time (1 s) before the optics lost this tool:
  /// the held bias is not trusted.
  kFlagFieldChanged = 1u << 5,
  /// EM alone carries the pose and the calibration's local error where its sensors are
  /// (`field::LocalErrorMap`) is what puts its bound beyond the error limit: not `Ok` here.
  kFlagCalibrationError = 1u << 6,
};

/// One served pose of one tool. Default-constructed it is `Invalid`, from no source.
struct ToolPose {
  std::uint32_t tool = 0;  ///< tool index in the session
  double t_s = 0.0;        ///< time the pose was served for (host clock, s)
  Pose T_ref_tool;         ///< tool frame into the reference frame (mm); meaningful unless Missing/Invalid
  Source source = Source::None;
  TrackingStatus status = TrackingStatus::Invalid;
  /// Bound on the error of the tool origin's position (mm); +inf when unknown.
  double error_bound_mm = std::numeric_limits<double>::infinity();
  /// The systematic part of error_bound_mm (mm): what EM's calibration or held bias may
  /// leave; 0 for a pose from the optics alone.
  double error_bound_systematic_mm = 0.0;
  /// t_s minus the time of the measurement the pose comes from (s); +inf without one.
  double age_s = std::numeric_limits<double>::infinity();
  std::uint32_t flags = 0;  ///< `ToolPoseFlag` bits
};

}  // namespace hybridtrack
