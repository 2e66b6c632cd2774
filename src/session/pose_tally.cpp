#include "hybridtrack/session/pose_tally.hpp"

#include <algorithm>

namespace hybridtrack::session {

double ToolTally::ok_error_mean_mm(bool has_truth) const {
  return has_truth && ok ? ok_error_sum / static_cast<double>(ok) : std::numeric_limits<double>::quiet_NaN();
}

PoseTally::PoseTally(std::size_t tools, double error_limit_mm, const TruthSource* truth)
    : error_limit_mm_(error_limit_mm), truth_(truth), T_true_(tools), judged_(tools), tally_(tools) {}

std::span<const JudgedPose> PoseTally::add(std::span<const ToolPose> poses) {
  const std::size_t n = std::min(poses.size(), tally_.size());
  if (n == 0) return {};
  const double t = poses[0].t_s;
  if (truth_ != nullptr) truth_->true_poses(t, T_true_);
  std::lock_guard lock(mutex_);
  for (std::size_t k = 0; k < n; ++k) {
    JudgedPose& j = judged_[k];
    j.pose = poses[k];
    j.error_mm = truth_ != nullptr ? (poses[k].T_ref_tool.translation() - T_true_[k].translation()).norm()
                                   : std::numeric_limits<double>::quiet_NaN();
    ToolTally& s = tally_[k];
    if (s.served == 0) s.first_t = t;
    s.last_t = t;
    ++s.served;
    ++s.by_source[static_cast<std::size_t>(j.pose.source)];
    if (j.pose.status == TrackingStatus::Ok) {
      ++s.ok;
      if (truth_ != nullptr) {
        s.ok_error_sum += j.error_mm;
        s.ok_error_max = std::max(s.ok_error_max, j.error_mm);
        if (j.error_mm > j.pose.error_bound_mm) ++s.ok_above_bound;
        if (j.error_mm > error_limit_mm_) ++s.ok_above_limit;
      }
    }
    s.last = j;
  }
  return {judged_.data(), n};
}

std::vector<ToolTally> PoseTally::snapshot() const {
  std::lock_guard lock(mutex_);
  return tally_;
}

}  // namespace hybridtrack::session
