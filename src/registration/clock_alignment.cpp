#include "hybridtrack/registration/clock_alignment.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "hybridtrack/core/numbers.hpp"
#include "speed_series.hpp"

namespace hybridtrack::registration {
namespace {

constexpr std::size_t kMinClockSegments = 3;

Result<void> check_clock_options(const ClockAlignmentOptions& o) {
  const auto positive = [](double v) { return std::isfinite(v) && v > 0.0; };
  if (!positive(o.max_offset_s)) {
    return fail(ErrorCode::InvalidArgument, fmt::format("max_offset_s {} is not finite and > 0", o.max_offset_s));
  }
  if (!positive(o.coarse_step_s) || o.coarse_step_s > 0.25 * o.max_offset_s) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("coarse_step_s {} is not finite, > 0 and <= max_offset_s / 4", o.coarse_step_s));
  }
  if (!positive(o.coarse_speed_window_s)) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("coarse_speed_window_s {} is not finite and > 0", o.coarse_speed_window_s));
  }
  if (!positive(o.max_gap_s)) {
    return fail(ErrorCode::InvalidArgument, fmt::format("max_gap_s {} is not finite and > 0", o.max_gap_s));
  }
  if (!(o.min_overlap_fraction > 0.0 && o.min_overlap_fraction <= 1.0)) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("min_overlap_fraction {} is not in (0, 1]", o.min_overlap_fraction));
  }
  if (!(o.max_second_peak_ratio > 0.0 && o.max_second_peak_ratio <= 1.0)) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("max_second_peak_ratio {} is not in (0, 1]", o.max_second_peak_ratio));
  }
  if (!positive(o.refine.max_lag_s) || !(o.refine.max_lag_s > o.coarse_step_s)) {
    return fail(ErrorCode::InvalidArgument, fmt::format("refine.max_lag_s {} is not finite and > coarse_step_s {}",
                                                        o.refine.max_lag_s, o.coarse_step_s));
  }
  if (!std::isfinite(o.refine.min_speed_sd_mm_s) || !(o.refine.min_speed_sd_mm_s >= 0.0)) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("refine.min_speed_sd_mm_s {} is not finite and >= 0", o.refine.min_speed_sd_mm_s));
  }
  if (!(o.refine.min_correlation > 0.0 && o.refine.min_correlation <= 1.0)) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("refine.min_correlation {} is not in (0, 1]", o.refine.min_correlation));
  }
  if (o.segments < kMinClockSegments) {
    return fail(ErrorCode::InvalidArgument, fmt::format("segments {} is below {}", o.segments, kMinClockSegments));
  }
  return {};
}

/// The speed of a series on its own grid t.front() + k step (mm/s): positions interpolated
/// linearly (NaN across gaps longer than max_gap_s), then |p[k + h] - p[k - h]| / (2 h step)
/// with h steps of half the window.
std::vector<double> grid_speeds(std::span<const double> t, std::span<const Eigen::Vector3d> p, double step,
                                double window_s, double max_gap_s) {
  const auto count = static_cast<std::size_t>(std::floor((t.back() - t.front()) / step)) + 1;
  const std::size_t h = std::max<std::size_t>(1, static_cast<std::size_t>(std::llround(0.5 * window_s / step)));
  return detail::speeds(detail::resample(t, p, t.front(), step, count, max_gap_s), h, step);
}

using SpeedSpread = detail::Spread;

SpeedSpread speed_spread(const std::vector<double>& v) { return detail::spread_of(v); }

/// Normalised cross-correlation of ref[k] with mov[k + d] over the points both have; -Inf
/// with fewer than `min_points` or no variation.
double shifted_ncc(const std::vector<double>& ref, const std::vector<double>& mov, long long d,
                   std::size_t min_points) {
  const detail::ShiftedCorrelation c = detail::shifted_correlation(ref, mov, d);
  if (c.points < min_points || c.points < 3) return -kInf;
  return c.ncc;
}

/// Offsets refined on `segments` disjoint parts of the overlap (reference clock), each
/// against the whole moving series shifted by `offset_s`; the usable ones' offsets (s).
std::vector<double> segment_offsets(std::span<const double> ref_t, std::span<const Eigen::Vector3d> ref_p,
                                    std::span<const double> mov_shifted_t, std::span<const Eigen::Vector3d> mov_p,
                                    double offset_s, const ClockAlignmentOptions& o) {
  const double a = std::max(ref_t.front(), mov_shifted_t.front());
  const double b = std::min(ref_t.back(), mov_shifted_t.back());
  std::vector<double> out;
  if (!(b > a)) return out;
  const double length = (b - a) / static_cast<double>(o.segments);
  for (std::size_t s = 0; s < o.segments; ++s) {
    const double from = a + static_cast<double>(s) * length;
    const double to = from + length;
    const auto first = static_cast<std::size_t>(std::lower_bound(ref_t.begin(), ref_t.end(), from) - ref_t.begin());
    const auto last = static_cast<std::size_t>(std::upper_bound(ref_t.begin(), ref_t.end(), to) - ref_t.begin());
    if (last < first + 2) continue;
    const Result<TemporalCalibrationReport> r = estimate_time_offset(
        ref_t.subspan(first, last - first), ref_p.subspan(first, last - first), mov_shifted_t, mov_p, o.refine);
    if (r && r->usable()) out.push_back(offset_s + r->lag_s);
  }
  return out;
}

}  // namespace

bool ClockAlignmentReport::usable() const {
  return degeneracy().empty();
}

std::string ClockAlignmentReport::degeneracy() const {
  if (std::min(reference_speed_sd_mm_s, moving_speed_sd_mm_s) < min_speed_sd_mm_s) {
    return fmt::format("too little motion: speed sd {:.2f} / {:.2f} mm/s, below {:.2f}", reference_speed_sd_mm_s,
                       moving_speed_sd_mm_s, min_speed_sd_mm_s);
  }
  if (!refined) return "no searched offset has enough overlap of the two series with speed variation";
  if (at_search_edge) {
    return fmt::format("the coarse peak is at the edge of the searched offsets ({:.3f} s): the offset may be beyond",
                       coarse_offset_s);
  }
  if (second_peak_correlation >= max_second_peak_ratio * coarse_correlation) {
    return fmt::format(
        "ambiguous: a second peak {:.3f} at {:.3f} s is {:.0f} % of the first ({:.3f} at {:.3f} s), "
        "above {:.0f} %",
        second_peak_correlation, second_peak_offset_s, 100.0 * second_peak_correlation / coarse_correlation,
        coarse_correlation, coarse_offset_s, 100.0 * max_second_peak_ratio);
  }
  if (!(correlation >= min_correlation)) {
    return fmt::format("weak correlation {:.3f} at the peak, below {:.3f}", correlation, min_correlation);
  }
  if (!refine_degeneracy.empty()) return "refinement: " + refine_degeneracy;
  if (!std::isfinite(uncertainty_s)) {
    return fmt::format("no uncertainty: only {} segments gave a usable estimate, {} needed", segments_used,
                       kMinClockSegments);
  }
  return {};
}

Result<ClockAlignmentReport> align_clocks(std::span<const double> reference_t_s,
                                          std::span<const Eigen::Vector3d> reference_p_mm,
                                          std::span<const double> moving_t_s,
                                          std::span<const Eigen::Vector3d> moving_p_mm,
                                          const ClockAlignmentOptions& o) {
  if (auto r = check_clock_options(o); !r) return std::unexpected(r.error());
  if (auto r = detail::check_series("reference", reference_t_s, reference_p_mm); !r) return std::unexpected(r.error());
  if (auto r = detail::check_series("moving", moving_t_s, moving_p_mm); !r) return std::unexpected(r.error());

  ClockAlignmentReport report;
  report.min_speed_sd_mm_s = o.refine.min_speed_sd_mm_s;
  report.min_correlation = o.refine.min_correlation;
  report.max_second_peak_ratio = o.max_second_peak_ratio;

  // Coarse: each series' speed on its own grid; offset L = (tm0 - tr0) + d step compares
  // ref[k] with mov[k + d].
  const double step = o.coarse_step_s;
  const std::vector<double> ref =
      grid_speeds(reference_t_s, reference_p_mm, step, o.coarse_speed_window_s, o.max_gap_s);
  const std::vector<double> mov = grid_speeds(moving_t_s, moving_p_mm, step, o.coarse_speed_window_s, o.max_gap_s);
  const SpeedSpread ref_spread = speed_spread(ref);
  const SpeedSpread mov_spread = speed_spread(mov);
  report.reference_speed_sd_mm_s = ref_spread.sd;
  report.moving_speed_sd_mm_s = mov_spread.sd;

  const double c = moving_t_s.front() - reference_t_s.front();
  const auto d_min = static_cast<long long>(std::ceil((-o.max_offset_s - c) / step));
  const auto d_max = static_cast<long long>(std::floor((o.max_offset_s - c) / step));
  if (d_max < d_min) return report;  // no offset in range: refined stays false
  const auto min_points = static_cast<std::size_t>(
      std::ceil(o.min_overlap_fraction * static_cast<double>(std::min(ref_spread.valid, mov_spread.valid))));
  std::vector<double> ncc(static_cast<std::size_t>(d_max - d_min + 1));
  for (std::size_t i = 0; i < ncc.size(); ++i) {
    ncc[i] = shifted_ncc(ref, mov, d_min + static_cast<long long>(i), min_points);
  }
  const auto peak = static_cast<std::size_t>(std::max_element(ncc.begin(), ncc.end()) - ncc.begin());
  if (!std::isfinite(ncc[peak])) return report;
  const auto offset_at = [&](double i) { return c + (static_cast<double>(d_min) + i) * step; };

  const bool left = peak > 0 && std::isfinite(ncc[peak - 1]);
  const bool right = peak + 1 < ncc.size() && std::isfinite(ncc[peak + 1]);
  double sub = 0.0;  // sub-step by a parabola through the peak and its neighbours
  if (left && right) {
    const double denom = ncc[peak - 1] - 2.0 * ncc[peak] + ncc[peak + 1];
    if (denom < 0.0) sub = std::clamp(0.5 * (ncc[peak - 1] - ncc[peak + 1]) / denom, -0.5, 0.5);
  }
  report.coarse_offset_s = offset_at(static_cast<double>(peak) + sub);
  report.coarse_correlation = ncc[peak];
  report.at_search_edge = !left || !right;

  // The peak's lobe: where the correlation stays above half the peak; the second peak is the
  // highest local maximum outside it (not the lobe's own flank).
  std::size_t lo = peak, hi = peak;
  while (lo > 0 && std::isfinite(ncc[lo - 1]) && ncc[lo - 1] > 0.5 * ncc[peak]) --lo;
  while (hi + 1 < ncc.size() && std::isfinite(ncc[hi + 1]) && ncc[hi + 1] > 0.5 * ncc[peak]) ++hi;
  for (std::size_t i = 0; i < ncc.size(); ++i) {
    if (i >= lo && i <= hi) continue;
    const bool local_max = (i == 0 || !(ncc[i - 1] > ncc[i])) && (i + 1 == ncc.size() || !(ncc[i + 1] > ncc[i]));
    if (local_max && std::isfinite(ncc[i]) && ncc[i] > report.second_peak_correlation) {
      report.second_peak_correlation = ncc[i];
      report.second_peak_offset_s = offset_at(static_cast<double>(i));
    }
  }

  // Fine: estimate_time_offset around the coarse peak.
  std::vector<double> shifted(moving_t_s.begin(), moving_t_s.end());
  for (double& t : shifted) t -= report.coarse_offset_s;
  const Result<TemporalCalibrationReport> fine =
      estimate_time_offset(reference_t_s, reference_p_mm, shifted, moving_p_mm, o.refine);
  if (!fine) {
    return std::unexpected(
        fine.error().with_context(fmt::format("refining the coarse clock offset {:.3f} s", report.coarse_offset_s)));
  }
  report.refined = true;
  report.offset_s = report.coarse_offset_s + fine->lag_s;
  report.correlation = fine->correlation;
  report.refine_degeneracy = fine->degeneracy();

  // Uncertainty: the spread of the offsets refined on disjoint segments.
  for (double& t : shifted) t += report.coarse_offset_s - report.offset_s;
  const std::vector<double> parts =
      segment_offsets(reference_t_s, reference_p_mm, shifted, moving_p_mm, report.offset_s, o);
  report.segments_used = parts.size();
  if (parts.size() >= kMinClockSegments) {
    double mean = 0.0;
    for (const double x : parts) mean += x;
    mean /= static_cast<double>(parts.size());
    double ss = 0.0;
    for (const double x : parts) ss += (x - mean) * (x - mean);
    report.segment_spread_s = std::sqrt(ss / static_cast<double>(parts.size() - 1));
    report.uncertainty_s = report.segment_spread_s / std::sqrt(static_cast<double>(parts.size()));
  }
  return report;
}

}  // namespace hybridtrack::registration
