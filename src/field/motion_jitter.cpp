#include "hybridtrack/field/motion_jitter.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <numbers>

#include "hybridtrack/core/numbers.hpp"
#include "hybridtrack/core/statistics.hpp"

namespace hybridtrack::field {
namespace {

/// 1.4826 x the median absolute deviation from the median: the sd of a normal sample.
double robust_sd(std::vector<double>& v) {
  if (v.empty()) return kNaN;
  const double median = upper_median_in_place(v);
  for (double& x : v) x = std::abs(x - median);
  return 1.4826 * upper_median_in_place(v);
}

double median_of(std::vector<double> v) { return upper_median_in_place(v); }

/// Rotation from a to b as a rotation vector (rad), in a's frame.
Eigen::Vector3d rotation_step(const Eigen::Quaterniond& a, const Eigen::Quaterniond& b) {
  const Eigen::AngleAxisd aa(a.conjugate() * b);
  double angle = aa.angle();
  Eigen::Vector3d axis = aa.axis();
  if (angle > std::numbers::pi) angle -= 2.0 * std::numbers::pi;
  return angle * axis;
}

}  // namespace

MotionJitterWindows motion_jitter_windows(std::span<const double> t_s, std::span<const Pose> T_em_sensor,
                                          const MotionJitterOptions& options) {
  MotionJitterWindows out;
  const std::size_t n = std::min(t_s.size(), T_em_sensor.size());
  if (n < 3 || !(options.window_s > 0.0) || !(options.max_gap_factor > 1.0)) return out;
  // Finite readings in increasing time.
  std::vector<std::size_t> keep;
  keep.reserve(n);
  for (std::size_t i = 0; i < n; ++i) {
    const Pose& p = T_em_sensor[i];
    if (!std::isfinite(t_s[i]) || !p.translation().allFinite() || !p.rotation().coeffs().allFinite()) continue;
    if (!keep.empty() && !(t_s[i] > t_s[keep.back()])) continue;
    keep.push_back(i);
  }
  if (keep.size() < 3) return out;
  std::vector<double> spacing;
  spacing.reserve(keep.size());
  for (std::size_t j = 1; j < keep.size(); ++j) spacing.push_back(t_s[keep[j]] - t_s[keep[j - 1]]);
  const double max_step = options.max_gap_factor * median_of(spacing);

  std::array<std::vector<double>, 3> d2p, d2r;
  std::vector<double> range;
  const auto close_window = [&] {
    if (range.size() >= options.min_triplets) {
      double var_p = 0.0, var_r = 0.0;
      for (int a = 0; a < 3; ++a) {
        const double sp = robust_sd(d2p[a]), sr = robust_sd(d2r[a]);
        var_p += sp * sp;
        var_r += sr * sr;
      }
      // Second differences have 6 sigma^2; per axis sigma from the mean over axes, the
      // orientation as an RMS angle over the three axes.
      out.sd_mm.push_back(std::sqrt(var_p / 3.0 / 6.0));
      out.rotation_sd_deg.push_back(std::sqrt(var_r / 6.0) * 180.0 / std::numbers::pi);
      out.range_mm.push_back(median_of(range));
    }
    for (auto& v : d2p) v.clear();
    for (auto& v : d2r) v.clear();
    range.clear();
  };
  double window_start = t_s[keep[1]];
  for (std::size_t j = 1; j + 1 < keep.size(); ++j) {
    const std::size_t a = keep[j - 1], b = keep[j], c = keep[j + 1];
    if (t_s[b] - window_start >= options.window_s) {
      close_window();
      window_start = t_s[b];
    }
    if (t_s[b] - t_s[a] > max_step || t_s[c] - t_s[b] > max_step) continue;
    const Pose& A = T_em_sensor[a];
    const Pose& B = T_em_sensor[b];
    const Pose& C = T_em_sensor[c];
    const Eigen::Vector3d d2 = C.translation() - 2.0 * B.translation() + A.translation();
    // A step's rotation vector is its own axis, the same in the frames of both its ends.
    const Eigen::Vector3d w1 = rotation_step(A.rotation(), B.rotation());
    const Eigen::Vector3d w2 = rotation_step(B.rotation(), C.rotation());
    const Eigen::Vector3d r2 = w2 - w1;
    for (int k = 0; k < 3; ++k) {
      d2p[k].push_back(d2[k]);
      d2r[k].push_back(r2[k]);
    }
    range.push_back(B.translation().norm());
  }
  close_window();
  return out;
}

void append_windows(MotionJitterWindows& all, const MotionJitterWindows& more) {
  all.range_mm.insert(all.range_mm.end(), more.range_mm.begin(), more.range_mm.end());
  all.sd_mm.insert(all.sd_mm.end(), more.sd_mm.begin(), more.sd_mm.end());
  all.rotation_sd_deg.insert(all.rotation_sd_deg.end(), more.rotation_sd_deg.begin(), more.rotation_sd_deg.end());
}

}  // namespace hybridtrack::field
