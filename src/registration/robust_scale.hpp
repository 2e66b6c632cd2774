#pragma once
// Robust noise scale of 3-D residual norms, shared by the robust estimators.
// For isotropic Gaussian noise of sigma per axis, |r| / sigma follows a chi distribution
// with 3 degrees of freedom: its median is 1.5382 and its 99.9 % quantile 4.0331.

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <random>
#include <span>
#include <vector>

namespace hybridtrack::registration::detail {

inline constexpr double kChi3Median = 1.5382;  // sqrt(chi2_3 median 2.3660)

/// Per-axis sigma from the median of residual norms, with Rousseeuw's finite-sample
/// correction (1 + 5 / (n - p)) for p estimated parameters.
inline double sigma_from_median_norm(double median_norm, std::size_t n, std::size_t p) {
  const double correction = n > p ? 1.0 + 5.0 / static_cast<double>(n - p) : 1.0;
  return correction * median_norm / kChi3Median;
}

/// Per-axis sigma from the RMS of inlier residual norms with p parameters fitted on
/// 3n coordinates: E[sum |r|^2] = (3n - p) sigma^2.
inline double sigma_from_rms_norm(double rms_norm, std::size_t n, std::size_t p) {
  const double dof = 3.0 * static_cast<double>(n) - static_cast<double>(p);
  if (dof <= 0.0) return 0.0;
  return rms_norm * std::sqrt(3.0 * static_cast<double>(n) / dof) / std::sqrt(3.0);
}

/// Median of `values` (copied into `scratch`, which is reused between calls).
inline double median(std::span<const double> values, std::vector<double>& scratch) {
  scratch.assign(values.begin(), values.end());
  if (scratch.empty()) return 0.0;
  const auto mid = scratch.begin() + static_cast<std::ptrdiff_t>(scratch.size() / 2);
  std::nth_element(scratch.begin(), mid, scratch.end());
  return *mid;
}

/// `k` distinct indices below `n`, drawn uniformly (k small, n >= k).
template <std::size_t K>
std::array<std::size_t, K> draw_distinct(std::size_t n, std::mt19937_64& rng) {
  std::array<std::size_t, K> out{};
  std::uniform_int_distribution<std::size_t> pick(0, n - 1);
  for (std::size_t i = 0; i < K; ++i) {
    bool fresh = false;
    while (!fresh) {
      out[i] = pick(rng);
      fresh = std::find(out.begin(), out.begin() + static_cast<std::ptrdiff_t>(i), out[i]) ==
              out.begin() + static_cast<std::ptrdiff_t>(i);
    }
  }
  return out;
}

}  // namespace hybridtrack::registration::detail
