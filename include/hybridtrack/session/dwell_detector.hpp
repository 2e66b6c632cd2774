#pragma once
/// Finds the still periods ("dwells") of one tool in its optical pose stream, for calibrating
/// live devices: a person holds the marker still for a moment at each place, and the dwell's
/// averaged EM and optical poses make one calibration pair (paper 2.1 used a grid of such
/// poses; a hand-held marker gives scattered ones).
///
/// A dwell is a stretch of at least `min_duration_s` over which every pose's origin lies
/// within `max_translation_mm` of the mean origin of the stretch so far and its rotation
/// within `max_rotation_deg` of the stretch's first pose, with no gap in the stream longer
/// than `max_gap_s`. (Against the mean, the device's jitter does not end a hold: a Polaris
/// stylus origin scatters about 0.15 mm per axis.) It is reported when it ends (motion, a gap, or
/// `flush`), trimmed by `trim_s` at both ends, so that neither device's latency nor the
/// motion blur at the start and end of the hold enters the averages.

#include <limits>
#include <optional>

#include "hybridtrack/core/pose.hpp"

namespace hybridtrack::session {

/// Settings of `DwellDetector` (mm, deg, s).
struct DwellOptions {
  double min_duration_s = 1.0;     ///< a shorter hold is not a dwell, > 2 trim_s
  double max_translation_mm = 1.5;  ///< marker origin within this of the hold's mean origin
  double max_rotation_deg = 2.0;    ///< and its rotation within this of the hold's first pose
  double max_gap_s = 0.25;          ///< a longer gap between poses ends the hold
  double trim_s = 0.2;              ///< left out at both ends of a dwell, >= 0
};

/// One dwell: the times it covers after trimming (s, the stream's clock).
struct Dwell {
  double t_start_s = 0.0;
  double t_end_s = 0.0;
};

/// The dwell detector of one tool (see the file comment). No allocation.
class DwellDetector {
 public:
  explicit DwellDetector(const DwellOptions& options = {}) : options_(options) {}

  /// Feeds one optical pose of the tool at `t_s` (non-decreasing); `seen` false for a frame
  /// in which the tool was not seen (ends a hold). Returns the dwell that this pose ended.
  [[nodiscard]] std::optional<Dwell> push(double t_s, const Pose& T_opt_tool, bool seen);
  /// Ends the stream: the hold in progress, if it is a dwell.
  [[nodiscard]] std::optional<Dwell> flush();
  /// A hold of at least the minimum duration is in progress (the tool is being held still).
  [[nodiscard]] bool holding() const { return anchored_ && last_t_s_ - start_t_s_ >= options_.min_duration_s; }
  /// Start of the hold in progress (s); +inf when none: samples before it can no longer be
  /// part of a dwell.
  [[nodiscard]] double hold_start_s() const {
    return anchored_ ? start_t_s_ : std::numeric_limits<double>::infinity();
  }

 private:
  std::optional<Dwell> end_hold();

  DwellOptions options_;
  bool anchored_ = false;
  Pose anchor_;
  Eigen::Vector3d sum_mm_ = Eigen::Vector3d::Zero();  ///< of the hold's origins
  double count_ = 0.0;
  double start_t_s_ = 0.0;
  double last_t_s_ = 0.0;
};

}  // namespace hybridtrack::session
