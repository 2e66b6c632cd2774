#pragma once
/// Summary statistics of a set of errors (mm or deg), as every accuracy table reports them.

#include <cstddef>
#include <limits>
#include <span>

namespace hybridtrack {

/// Count, mean, sample standard deviation, median, 95th percentile and maximum of a sample.
/// Percentiles are nearest-rank (the smallest value with at least p % of the sample at or
/// below it). Without values every figure is NaN; with one value sd is 0.
struct Summary {
  std::size_t count = 0;
  double mean = std::numeric_limits<double>::quiet_NaN();
  double sd = std::numeric_limits<double>::quiet_NaN();
  double median = std::numeric_limits<double>::quiet_NaN();
  double p95 = std::numeric_limits<double>::quiet_NaN();
  double max = std::numeric_limits<double>::quiet_NaN();
};

/// Summarises `values` (which must be finite).
[[nodiscard]] Summary summarize(std::span<const double> values);

/// Nearest-rank percentile `p` (0 < p <= 100) of `values`; NaN when empty.
[[nodiscard]] double percentile(std::span<const double> values, double p);

/// The upper median of `values` (the element at n / 2 in sorted order: the median for odd
/// n, the larger middle value for even n), reordering `values` in place (no allocation);
/// NaN when empty. For the robust figures (MAD) that scan many windows.
[[nodiscard]] double upper_median_in_place(std::span<double> values);

}  // namespace hybridtrack
