#pragma once
/// The paper's acquisition cycle (section 2.1, Fig. 1), the `arbitration` baseline of the
/// hybrid tracker: on each request report the optical tracker if it can deliver; otherwise
/// take the EM reading, and if it is valid (corrected and not flagged by detection) report
/// it, transformed into optical space; otherwise report that no valid data is available.

#include <cstdint>
#include <limits>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/core/pose.hpp"
#include "hybridtrack/core/tracking_status.hpp"
#include "hybridtrack/fusion/tool_pose.hpp"

namespace hybridtrack::fusion {

/// The newest measurement of a tool from one tracker, already in the reference frame (for
/// EM: corrected, registered and judged by the detectors). Default-constructed: none.
struct Candidate {
  bool present = false;  ///< false: this tracker has not measured the tool yet
  double t_s = 0.0;      ///< measurement time (host clock, s)
  Pose T_ref_tool;       ///< tool frame into the reference frame (mm)
  /// Ok, or why not: Missing (not seen), Distorted (a detector fired), OutOfVolume
  /// (outside the calibrated volume), Invalid.
  TrackingStatus status = TrackingStatus::Invalid;
  double error_mm = std::numeric_limits<double>::infinity();  ///< error bound of the position (mm)
};

/// Settings of `arbitrate` (times in s, lengths in mm).
struct ArbitrationOptions {
  double max_optical_age_s = 0.05;  ///< an older optical pose cannot deliver ("sampling rate sufficient")
  double max_em_age_s = 0.05;       ///< an older EM pose is not current
  double error_limit_mm = 2.0;      ///< a larger error bound is `Uncertain`, never `Ok`
  double missing_after_s = 0.5;     ///< with nothing current: `Stale` up to this age, then `Missing`
};

/// Checks the options: ages and limits finite and > 0, missing_after_s >= both maximum ages.
/// The message names the field and its value.
[[nodiscard]] Result<void> validate(const ArbitrationOptions& options);

/// The pose served for `tool` at `t_request_s` (Fig. 1), in this order:
///  1. the optical candidate when it is Ok, current (age <= max_optical_age_s) and its bound
///     is within error_limit_mm: source Optical, status Ok;
///  2. else the EM candidate under the same conditions (max_em_age_s): source Em, status Ok;
///  3. else no valid data. The pose shown with it is the first current candidate that holds
///     one (optical, then EM; Missing and Invalid hold none), with its own status, or
///     `Uncertain` when it was Ok but its bound exceeds the limit. With no such candidate,
///     the newest candidate of any age that holds a pose is served `Stale` when it is at
///     most missing_after_s old; otherwise the tool is `Missing` (with no pose).
/// The error bound and age are those of the candidate served (+inf without one). A candidate
/// from the future (t_s > t_request_s) counts as current with age 0. Allocation-free.
[[nodiscard]] ToolPose arbitrate(std::uint32_t tool, double t_request_s, const Candidate& optical, const Candidate& em,
                                 const ArbitrationOptions& options = {});

}  // namespace hybridtrack::fusion
