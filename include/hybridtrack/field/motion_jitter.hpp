#pragma once
/// The EM tracker's jitter measured on a moving sensor, for calibrations made from free-hand
/// motion (no still dwells). White noise of per-axis sigma on consecutive readings of a
/// uniformly sampled sensor gives second differences x[k+1] - 2 x[k] + x[k-1] of sd
/// sqrt(6) sigma, while smooth motion adds only a dt^2 (0.05 mm at 1 m/s^2 and 144 Hz). Per
/// window of `window_s`, a robust sd (1.4826 x the median absolute deviation) of the second
/// differences per axis gives the window's per-axis position sigma and RMS orientation
/// angle; the windows feed `fit_em_jitter_law` as its dwells. Being robust, it measures the
/// noise's core: heavy tails and bursts are the detectors' business.

#include <span>
#include <vector>

#include "hybridtrack/core/pose.hpp"

namespace hybridtrack::field {

struct MotionJitterOptions {
  double window_s = 1.0;  ///< length of one window (s), > 0
  /// A triplet of readings whose spacing exceeds this many times the median spacing is
  /// skipped (a dropout); > 1.
  double max_gap_factor = 1.5;
  std::size_t min_triplets = 50;  ///< a window with fewer is dropped
};

/// Per window: the sensor's median range from the emitter (mm), its per-axis position sigma
/// (mm) and RMS orientation angle (deg), as `fit_em_jitter_law` takes them.
struct MotionJitterWindows {
  std::vector<double> range_mm, sd_mm, rotation_sd_deg;
};

/// The windows of one sensor's readings: `t_s` increasing measurement times (s) and its
/// T_em_sensor (mm). Readings out of order or non-finite are skipped; few readings give no
/// windows.
[[nodiscard]] MotionJitterWindows motion_jitter_windows(std::span<const double> t_s,
                                                        std::span<const Pose> T_em_sensor,
                                                        const MotionJitterOptions& options = {});

/// Appends `more`'s windows to `all` (windows of several sensors fit one law).
void append_windows(MotionJitterWindows& all, const MotionJitterWindows& more);

}  // namespace hybridtrack::field
