#include "hybridtrack/session/dwell_detector.hpp"

#include <cmath>

namespace hybridtrack::session {

std::optional<Dwell> DwellDetector::end_hold() {
  std::optional<Dwell> out;
  if (anchored_ && last_t_s_ - start_t_s_ >= options_.min_duration_s) {
    out = Dwell{start_t_s_ + options_.trim_s, last_t_s_ - options_.trim_s};
  }
  anchored_ = false;
  return out;
}

std::optional<Dwell> DwellDetector::push(double t_s, const Pose& T_opt_tool, bool seen) {
  if (!seen || !std::isfinite(t_s)) return end_hold();
  std::optional<Dwell> out;
  if (anchored_) {
    const bool gap = t_s - last_t_s_ > options_.max_gap_s;
    const Eigen::Vector3d mean = sum_mm_ / count_;
    const bool moved = (T_opt_tool.translation() - mean).norm() > options_.max_translation_mm ||
                       rotation_distance_deg(anchor_, T_opt_tool) > options_.max_rotation_deg;
    if (gap || moved) out = end_hold();
  }
  if (!anchored_) {
    anchored_ = true;
    anchor_ = T_opt_tool;
    start_t_s_ = t_s;
    sum_mm_.setZero();
    count_ = 0.0;
  }
  sum_mm_ += T_opt_tool.translation();
  count_ += 1.0;
  last_t_s_ = t_s;
  return out;
}

std::optional<Dwell> DwellDetector::flush() { return end_hold(); }

}  // namespace hybridtrack::session
