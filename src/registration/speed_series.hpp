#pragma once
// The speed series temporal calibration and clock alignment cross-correlate: a point's path
// checked, resampled on a regular grid (no interpolation across gaps) and turned into speeds.
// Private to `registration`.

#include <fmt/format.h>

#include <Eigen/Core>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>
#include <span>
#include <vector>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/core/numbers.hpp"

namespace hybridtrack::registration::detail {

/// Checks one series: as many times as positions, at least 2, finite, times increasing. The
/// message names the series ("reference", "moving") and the sample.
inline Result<void> check_series(const char* name, std::span<const double> t, std::span<const Eigen::Vector3d> p) {
  if (t.size() != p.size()) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("{} series has {} times but {} positions", name, t.size(), p.size()));
  }
  if (t.size() < 2) return fail(ErrorCode::InvalidArgument, fmt::format("{} series has fewer than 2 samples", name));
  for (std::size_t i = 0; i < t.size(); ++i) {
    if (!std::isfinite(t[i]) || !p[i].allFinite()) {
      return fail(ErrorCode::InvalidArgument, fmt::format("{} series: sample {} is not finite", name, i));
    }
    if (i > 0 && !(t[i] > t[i - 1])) {
      return fail(
          ErrorCode::InvalidArgument,
          fmt::format("{} series: time {} s at sample {} does not increase (previous {} s)", name, t[i], i, t[i - 1]));
    }
  }
  return {};
}

/// Positions on the grid t0 + k step, k < count; NaN where the series has no sample within
/// max_gap_s on both sides.
inline std::vector<Eigen::Vector3d> resample(std::span<const double> t, std::span<const Eigen::Vector3d> p, double t0,
                                             double step, std::size_t count, double max_gap_s) {
  std::vector<Eigen::Vector3d> out(count, Eigen::Vector3d::Constant(kNaN));
  std::size_t j = 0;  // t[j] <= tau < t[j + 1], advanced monotonically
  for (std::size_t k = 0; k < count; ++k) {
    const double tau = t0 + static_cast<double>(k) * step;
    if (tau < t.front() || tau > t.back()) continue;
    while (j + 1 < t.size() && t[j + 1] <= tau) ++j;
    if (j + 1 >= t.size()) {
      if (tau == t.back()) out[k] = p.back();
      continue;
    }
    const double gap = t[j + 1] - t[j];
    if (gap > max_gap_s) continue;
    const double s = (tau - t[j]) / gap;
    out[k] = (1.0 - s) * p[j] + s * p[j + 1];
  }
  return out;
}

/// Speeds |p[k + h] - p[k - h]| / (2 h step) on the same grid; NaN where either end is missing.
inline std::vector<double> speeds(const std::vector<Eigen::Vector3d>& p, std::size_t h, double step) {
  std::vector<double> v(p.size(), kNaN);
  for (std::size_t k = h; k + h < p.size(); ++k) {
    const Eigen::Vector3d d = p[k + h] - p[k - h];
    if (d.allFinite()) v[k] = d.norm() / (2.0 * static_cast<double>(h) * step);
  }
  return v;
}

/// Sample standard deviation of the finite values of `v` (0 with fewer than two), and how many
/// there are.
struct Spread {
  double sd = 0.0;
  std::size_t valid = 0;
};
inline Spread spread_of(const std::vector<double>& v) {
  double n = 0.0, sum = 0.0, sum2 = 0.0;
  for (const double x : v) {
    if (std::isnan(x)) continue;
    n += 1.0;
    sum += x;
    sum2 += x * x;
  }
  Spread s;
  s.valid = static_cast<std::size_t>(n);
  if (n >= 2.0) s.sd = std::sqrt(std::max(0.0, (sum2 - sum * sum / n) / (n - 1.0)));
  return s;
}

/// The normalised cross-correlation of ref[k] with mov[k + d] over the k where both are
/// finite, and how many such points there are; `ncc` is -Inf without variation in either.
struct ShiftedCorrelation {
  double ncc = -std::numeric_limits<double>::infinity();
  std::size_t points = 0;
};
inline ShiftedCorrelation shifted_correlation(const std::vector<double>& ref, const std::vector<double>& mov,
                                              long long d) {
  const auto n_ref = static_cast<long long>(ref.size());
  const auto n_mov = static_cast<long long>(mov.size());
  const long long k0 = std::max(0LL, -d);
  const long long k1 = std::min(n_ref, n_mov - d);
  double n = 0.0, sx = 0.0, sy = 0.0, sxx = 0.0, syy = 0.0, sxy = 0.0;
  for (long long k = k0; k < k1; ++k) {
    const double x = ref[static_cast<std::size_t>(k)];
    const double y = mov[static_cast<std::size_t>(k + d)];
    if (std::isnan(x) || std::isnan(y)) continue;
    n += 1.0;
    sx += x;
    sy += y;
    sxx += x * x;
    syy += y * y;
    sxy += x * y;
  }
  ShiftedCorrelation c;
  c.points = static_cast<std::size_t>(n);
  const double vx = n * sxx - sx * sx, vy = n * syy - sy * sy;
  if (vx > 0.0 && vy > 0.0) c.ncc = (n * sxy - sx * sy) / std::sqrt(vx * vy);
  return c;
}

}  // namespace hybridtrack::registration::detail
