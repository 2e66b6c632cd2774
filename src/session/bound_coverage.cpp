#include "hybridtrack/session/bound_coverage.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>

namespace hybridtrack::session {
namespace {

struct Timed {
  double t_s;
  Pose pose;
};

/// The pose at t interpolated from `series` (increasing times), or none across a gap.
std::optional<Pose> pose_at(const std::vector<Timed>& series, double t_s, double max_gap_s) {
  const auto it =
      std::upper_bound(series.begin(), series.end(), t_s, [](double t, const Timed& x) { return t < x.t_s; });
  if (it == series.begin() || it == series.end()) return std::nullopt;
  const Timed& b = *it;
  const Timed& a = *(it - 1);
  if (b.t_s - a.t_s > max_gap_s) return std::nullopt;
  return interpolate(a.pose, b.pose, (t_s - a.t_s) / (b.t_s - a.t_s));
}

/// The pairs whose time lies outside [from, to).
io::CalibrationPairs pairs_outside(const io::CalibrationPairs& pairs, const std::vector<double>& t, double from,
                                   double to) {
  io::CalibrationPairs out;
  for (std::size_t i = 0; i < pairs.size(); ++i) {
    if (t[i] >= from && t[i] < to) continue;
    out.p_em.push_back(pairs.p_em[i]);
    out.p_opt.push_back(pairs.p_opt[i]);
    if (pairs.has_orientation()) {
      out.q_em.push_back(pairs.q_em[i]);
      out.q_opt.push_back(pairs.q_opt[i]);
    }
    if (!pairs.sensor.empty()) out.sensor.push_back(pairs.sensor[i]);
    if (!pairs.line.empty()) out.line.push_back(pairs.line[i]);
  }
  return out;
}

/// A served EM pose inside a gap.
struct Judged {
  std::size_t gap;
  std::size_t tool;
  double t_s;
  Eigen::Vector3d p_mm;
  double bound_mm, systematic_mm;
};

}  // namespace

BoundCoverageReport measure_bound_coverage(const std::vector<Sample>& optical, const std::vector<Sample>& em,
                                           const std::vector<ToolDefinition>& tools, const io::CalibrationPairs& pairs,
                                           const std::vector<double>& pair_t_s,
                                           const field::CalibrateOptions& calibrate,
                                           const EngineOptionsFor& engine_options, const BoundCoverageOptions& options) {
  BoundCoverageReport report;
  if (optical.empty() || em.empty() || pair_t_s.size() != pairs.size() || options.gap_s.empty() ||
      options.phases == 0) {
    report.why_not = "no samples, no gaps, or pair times that do not match the pairs";
    return report;
  }
  const double t_begin = std::min(optical.front().time.host_s, em.front().time.host_s);
  const double t_end = std::max(optical.back().time.host_s, em.back().time.host_s);
  const double t_mid = 0.5 * (t_begin + t_end);

  std::vector<double> factors;
  std::vector<double> excess;  ///< per judged pose: error - bound (mm)
  std::size_t poses = 0, beyond = 0;
  std::size_t gap_id = 0;
  for (int half = 0; half < 2; ++half) {
    const double from = half == 0 ? t_begin : t_mid;
    const double to = half == 0 ? t_mid : t_end + 1.0;
    auto fitted = field::calibrate(pairs_outside(pairs, pair_t_s, from, to), calibrate);
    if (!fitted || !fitted->usable()) {
      report.why_not = fmt::format("the calibration without the {} half of the run: {}", half == 0 ? "first" : "second",
                                   fitted ? fitted->degeneracy() : fitted.error().message);
      return report;
    }
    const field::Calibration& calibration = fitted->calibration;
    fusion::EngineOptions o = engine_options(calibration);
    o.fusion.mode = fusion::FusionMode::Fused;
    o.fusion.em_systematic_extra_mm = 0.0;
    // The tools to occlude: a marker and EM sensors, not the reference.
    std::vector<char> occlude(tools.size(), 0);
    for (std::size_t k = 0; k < tools.size(); ++k) {
      occlude[k] = tools[k].has_optical() && tools[k].has_em() && (!o.reference_tool || *o.reference_tool != k);
    }
    // Optical truth by channel (measurement times on the host clock).
    std::vector<std::vector<Timed>> truth(tools.size());
    for (const Sample& s : optical) {
      if (s.status != TrackingStatus::Ok) continue;
      for (std::size_t k = 0; k < tools.size(); ++k) {
        if (!tools[k].has_optical() || tools[k].optical->channel != s.sensor_id) continue;
        const double t = s.time.host_s - o.optical_latency_s;
        if (truth[k].empty() || t > truth[k].back().t_s) truth[k].push_back(Timed{t, s.pose});
      }
    }

    for (std::size_t phase = 0; phase < options.phases; ++phase) {
      // The gaps of this schedule on the optical measurement clock: [start, end).
      std::vector<std::pair<double, double>> gaps;
      double t = from - o.optical_latency_s + options.settle_s +
                 static_cast<double>(phase) * options.visible_s / static_cast<double>(options.phases);
      for (std::size_t g = phase; t < to - o.optical_latency_s; ++g) {
        const double length = options.gap_s[g % options.gap_s.size()];
        gaps.emplace_back(t, t + length);
        t += length + options.visible_s;
      }
      const auto gap_of = [&gaps](double t_s) -> std::optional<std::size_t> {
        const auto it = std::upper_bound(gaps.begin(), gaps.end(), t_s,
                                         [](double x, const std::pair<double, double>& g) { return x < g.first; });
        if (it == gaps.begin()) return std::nullopt;
        const std::size_t i = static_cast<std::size_t>(it - gaps.begin()) - 1;
        return t_s < gaps[i].second ? std::optional<std::size_t>(i) : std::nullopt;
      };

      auto engine = fusion::FusionEngine::create(tools, calibration, o);
      if (!engine) {
        report.why_not = engine.error().message;
        return report;
      }
      std::vector<Judged> judged;
      const auto take = [&](std::span<const ToolPose> served) {
        for (const ToolPose& p : served) {
          if (p.tool >= tools.size() || !occlude[p.tool] || p.source != Source::Em) continue;
          if (!(p.error_bound_mm <= o.fusion.limits.error_limit_mm) || !(p.error_bound_systematic_mm > 0.0)) continue;
          const std::optional<std::size_t> g = gap_of(p.t_s);
          if (!g) continue;
          judged.push_back(Judged{gap_id + *g, p.tool, p.t_s, p.T_ref_tool.translation(), p.error_bound_mm,
                                  p.error_bound_systematic_mm});
        }
      };
      // Both devices in host receive order over this half.
      std::size_t i = 0, j = 0;
      while (i < optical.size() || j < em.size()) {
        const bool take_em = j < em.size() && (i >= optical.size() || em[j].time.host_s <= optical[i].time.host_s);
        Sample s = take_em ? em[j++] : optical[i++];
        if (s.time.host_s < from || s.time.host_s >= to) continue;
        if (!take_em) {
          for (std::size_t k = 0; k < tools.size(); ++k) {
            if (occlude[k] && tools[k].optical->channel == s.sensor_id &&
                gap_of(s.time.host_s - o.optical_latency_s)) {
              s.status = TrackingStatus::Missing;  // as an occluded tracker reports it
            }
          }
        }
        take(engine->push(s));
      }
      take(engine->flush());
      gap_id += gaps.size();

      // Judge each pose against the optical poses held back.
      std::vector<double> gap_max(gap_id, -std::numeric_limits<double>::infinity());
      std::vector<char> judged_gap(gap_id, 0);
      for (const Judged& x : judged) {
        const std::optional<Pose> T_opt_tool = pose_at(truth[x.tool], x.t_s, options.max_truth_gap_s);
        if (!T_opt_tool) continue;
        Eigen::Vector3d p_true = T_opt_tool->translation();
        if (o.reference_tool) {
          const std::optional<Pose> T_opt_ref = pose_at(truth[*o.reference_tool], x.t_s, options.max_truth_gap_s);
          if (!T_opt_ref) continue;
          p_true = T_opt_ref->inverse() * p_true;
        }
        const double error = (x.p_mm - p_true).norm();
        excess.push_back(error - x.bound_mm);
        ++poses;
        if (error > x.bound_mm) ++beyond;
        gap_max[x.gap] = std::max(gap_max[x.gap], error - x.bound_mm);
        judged_gap[x.gap] = 1;
      }
      for (std::size_t g = 0; g < gap_id; ++g) {
        if (judged_gap[g]) factors.push_back(gap_max[g]);
      }
    }
  }
  if (factors.empty()) {
    report.why_not = "no gap held an EM pose that could have been Ok";
    return report;
  }
  report.gap_excess_mm = factors;
  report.coverage.measured = true;
  // The confidence quantile of the poses' excess, with the finite-sample (conformal) rank
  // ceil((n + 1) level); beyond the largest when n is too small for the level.
  std::sort(excess.begin(), excess.end());
  const double rank = std::ceil((static_cast<double>(excess.size()) + 1.0) * options.confidence);
  const double q = rank > static_cast<double>(excess.size()) ? excess.back()
                                                              : excess[static_cast<std::size_t>(rank) - 1];
  report.coverage.extra_mm = std::max(0.0, q);
  report.coverage.confidence = options.confidence;
  report.worst_excess_mm = excess.back();
  report.coverage.gaps = factors.size();
  report.coverage.poses = poses;
  report.coverage.share_beyond = poses > 0 ? static_cast<double>(beyond) / static_cast<double>(poses) : 0.0;
  return report;
}

}  // namespace hybridtrack::session
