#include "hybridtrack/registration/temporal_calibration.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>

#include "hybridtrack/core/numbers.hpp"
#include "speed_series.hpp"

namespace hybridtrack::registration {
namespace {

using detail::check_series;
using detail::resample;
using detail::speeds;

double standard_deviation(const std::vector<double>& v) { return detail::spread_of(v).sd; }

}  // namespace

bool TemporalCalibrationReport::usable() const {
  return degeneracy().empty();
}

std::string TemporalCalibrationReport::degeneracy() const {
  if (std::min(reference_speed_sd_mm_s, moving_speed_sd_mm_s) < min_speed_sd_mm_s) {
    return fmt::format("too little motion: speed sd {:.2f} / {:.2f} mm/s, below {:.2f}", reference_speed_sd_mm_s,
                       moving_speed_sd_mm_s, min_speed_sd_mm_s);
  }
  if (!(correlation >= min_correlation)) {
    return fmt::format("weak correlation {:.3f} at the peak, below {:.3f}", correlation, min_correlation);
  }
  if (at_search_edge) return fmt::format("the peak is at the edge of the search range ({:.4f} s)", lag_s);
  return {};
}

Result<TemporalCalibrationReport> estimate_time_offset(std::span<const double> reference_t_s,
                                                       std::span<const Eigen::Vector3d> reference_p_mm,
                                                       std::span<const double> moving_t_s,
                                                       std::span<const Eigen::Vector3d> moving_p_mm,
                                                       const TemporalCalibrationOptions& o) {
  const auto positive = [](double v) { return std::isfinite(v) && v > 0.0; };
  if (!positive(o.max_lag_s))
    return fail(ErrorCode::InvalidArgument, fmt::format("max_lag_s {} is not finite and > 0", o.max_lag_s));
  if (!positive(o.step_s) || o.step_s > o.max_lag_s) {
    return fail(ErrorCode::InvalidArgument, fmt::format("step_s {} is not finite, > 0 and <= max_lag_s", o.step_s));
  }
  if (!positive(o.speed_window_s)) {
    return fail(ErrorCode::InvalidArgument, fmt::format("speed_window_s {} is not finite and > 0", o.speed_window_s));
  }
  if (!positive(o.max_gap_s))
    return fail(ErrorCode::InvalidArgument, fmt::format("max_gap_s {} is not finite and > 0", o.max_gap_s));
  if (!(o.min_speed_sd_mm_s >= 0.0) || !std::isfinite(o.min_speed_sd_mm_s)) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("min_speed_sd_mm_s {} is not finite and >= 0", o.min_speed_sd_mm_s));
  }
  if (!(o.min_correlation > 0.0 && o.min_correlation <= 1.0)) {
    return fail(ErrorCode::InvalidArgument, fmt::format("min_correlation {} is not in (0, 1]", o.min_correlation));
  }
  if (auto r = check_series("reference", reference_t_s, reference_p_mm); !r) return std::unexpected(r.error());
  if (auto r = check_series("moving", moving_t_s, moving_p_mm); !r) return std::unexpected(r.error());

  const double t0 = std::max(reference_t_s.front(), moving_t_s.front());
  const double t1 = std::min(reference_t_s.back(), moving_t_s.back());
  if (!(t1 - t0 >= 4.0 * o.max_lag_s)) {
    return fail(
        ErrorCode::InvalidArgument,
        fmt::format("the series overlap for {:.3f} s, less than 4 max_lag_s = {:.3f} s", t1 - t0, 4.0 * o.max_lag_s));
  }
  const auto lags = static_cast<std::size_t>(std::llround(o.max_lag_s / o.step_s));
  const auto count = static_cast<std::size_t>(std::floor((t1 - t0) / o.step_s)) + 1;
  const std::size_t h =
      std::max<std::size_t>(1, static_cast<std::size_t>(std::llround(0.5 * o.speed_window_s / o.step_s)));

  // The reference on [t0, t1]; the moving series on the same grid extended by the lags.
  const std::vector<double> ref =
      speeds(resample(reference_t_s, reference_p_mm, t0, o.step_s, count, o.max_gap_s), h, o.step_s);
  const double m0 = t0 - static_cast<double>(lags) * o.step_s;
  const std::vector<double> mov =
      speeds(resample(moving_t_s, moving_p_mm, m0, o.step_s, count + 2 * lags, o.max_gap_s), h, o.step_s);

  TemporalCalibrationReport report;
  report.min_speed_sd_mm_s = o.min_speed_sd_mm_s;
  report.min_correlation = o.min_correlation;
  report.reference_speed_sd_mm_s = standard_deviation(ref);
  report.moving_speed_sd_mm_s = standard_deviation(mov);

  // Normalised cross-correlation over the grid points both series have, per lag.
  std::vector<double> ncc(2 * lags + 1, -std::numeric_limits<double>::infinity());
  std::vector<std::size_t> used(ncc.size(), 0);
  for (std::size_t l = 0; l < ncc.size(); ++l) {  // lag (l - lags) steps
    const detail::ShiftedCorrelation c = detail::shifted_correlation(ref, mov, static_cast<long long>(l));
    used[l] = c.points;
    if (static_cast<double>(c.points) < 0.5 * static_cast<double>(count)) continue;  // too little overlap at this lag
    ncc[l] = c.ncc;
  }
  const auto peak = static_cast<std::size_t>(std::max_element(ncc.begin(), ncc.end()) - ncc.begin());
  double offset = 0.0;  // sub-step refinement by a parabola through the peak and its neighbours
  if (peak > 0 && peak + 1 < ncc.size() && std::isfinite(ncc[peak - 1]) && std::isfinite(ncc[peak + 1])) {
    const double denom = ncc[peak - 1] - 2.0 * ncc[peak] + ncc[peak + 1];
    if (denom < 0.0) offset = std::clamp(0.5 * (ncc[peak - 1] - ncc[peak + 1]) / denom, -0.5, 0.5);
  }
  report.lag_s = (static_cast<double>(peak) - static_cast<double>(lags) + offset) * o.step_s;
  report.correlation = std::isfinite(ncc[peak]) ? ncc[peak] : 0.0;
  report.samples = used[peak];
  report.at_search_edge = peak == 0 || peak + 1 == ncc.size();
  return report;
}

}  // namespace hybridtrack::registration
