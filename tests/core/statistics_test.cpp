#include "hybridtrack/core/statistics.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numeric>
#include <random>
#include <vector>

#include "hybridtrack/core/numbers.hpp"

namespace hybridtrack {
namespace {

TEST(Summarize, KnownAnswersForEightValues) {
  // Sorted: 2 4 4 4 5 5 7 9; mean 5, squared deviations sum to 32.
  const std::vector<double> v{5, 9, 4, 2, 7, 4, 5, 4};
  const Summary s = summarize(v);
  EXPECT_EQ(s.count, 8u);
  EXPECT_DOUBLE_EQ(s.mean, 5.0);
  EXPECT_DOUBLE_EQ(s.sd, std::sqrt(32.0 / 7.0));  // sample sd (n - 1), not 2 (population)
  EXPECT_EQ(s.median, 4.0);                        // rank ceil(0.5 * 8) = 4
  EXPECT_EQ(s.p95, 9.0);                           // rank ceil(0.95 * 8) = 8
  EXPECT_EQ(s.max, 9.0);
}

TEST(Summarize, KnownAnswersForThreeValues) {
  const std::vector<double> v{3.0, 1.0, 2.0};
  const Summary s = summarize(v);
  EXPECT_EQ(s.count, 3u);
  EXPECT_DOUBLE_EQ(s.mean, 2.0);
  EXPECT_DOUBLE_EQ(s.sd, 1.0);
  EXPECT_EQ(s.median, 2.0);  // rank ceil(1.5) = 2
  EXPECT_EQ(s.p95, 3.0);     // rank ceil(2.85) = 3
  EXPECT_EQ(s.max, 3.0);
}

TEST(Summarize, NearestRankIsNotInterpolated) {
  // 1..20 shuffled: an interpolating median would be 10.5 and p95 19.05.
  std::vector<double> v(20);
  std::iota(v.begin(), v.end(), 1.0);
  std::mt19937_64 rng(3);
  std::shuffle(v.begin(), v.end(), rng);
  const Summary s = summarize(v);
  EXPECT_EQ(s.count, 20u);
  EXPECT_DOUBLE_EQ(s.mean, 10.5);
  EXPECT_DOUBLE_EQ(s.sd, std::sqrt(35.0));  // sample variance of 1..n is n (n + 1) / 12
  EXPECT_EQ(s.median, 10.0);                // rank ceil(10) = 10
  EXPECT_EQ(s.p95, 19.0);                   // rank ceil(19) = 19: not the maximum
  EXPECT_EQ(s.max, 20.0);
}

TEST(Summarize, OneValueHasZeroSd) {
  const std::vector<double> v{3.25};
  const Summary s = summarize(v);
  EXPECT_EQ(s.count, 1u);
  EXPECT_EQ(s.mean, 3.25);
  EXPECT_EQ(s.sd, 0.0);
  EXPECT_EQ(s.median, 3.25);
  EXPECT_EQ(s.p95, 3.25);
  EXPECT_EQ(s.max, 3.25);
}

TEST(Summarize, EmptyGivesNaNEverywhere) {
  const Summary s = summarize(std::span<const double>());
  EXPECT_EQ(s.count, 0u);
  EXPECT_TRUE(std::isnan(s.mean));
  EXPECT_TRUE(std::isnan(s.sd));
  EXPECT_TRUE(std::isnan(s.median));
  EXPECT_TRUE(std::isnan(s.p95));
  EXPECT_TRUE(std::isnan(s.max));
}

TEST(Percentile, EmptyIsNaN) {
  EXPECT_TRUE(std::isnan(percentile(std::span<const double>(), 50.0)));
}

TEST(Percentile, HundredAndTinyPercentGiveMaximumAndMinimum) {
  const std::vector<double> v{4.0, -1.0, 8.5, 3.0};
  EXPECT_EQ(percentile(v, 100.0), 8.5);
  EXPECT_EQ(percentile(v, 1e-9), -1.0);
  EXPECT_EQ(percentile(v, 25.0), -1.0);   // rank 1: one value in four is 25 %
  EXPECT_EQ(percentile(v, 25.1), 3.0);    // rank 2
  EXPECT_EQ(percentile(v, 75.0), 4.0);    // rank 3
  EXPECT_EQ(v, (std::vector<double>{4.0, -1.0, 8.5, 3.0}));  // input untouched
}

TEST(Percentile, OfOneToHundredIsPForEveryWholePercent) {
  // Exactly p of the 100 values are <= p, so the nearest-rank p-th percentile is p itself.
  std::vector<double> v(100);
  std::iota(v.begin(), v.end(), 1.0);
  for (int p = 1; p <= 100; ++p) {
    EXPECT_EQ(percentile(v, static_cast<double>(p)), static_cast<double>(p)) << "p = " << p;
  }
}

TEST(Percentile, ExactRankBoundariesForTwentyFiveValues) {
  // 28 % of 25 values is exactly 7 values: the 7th smallest.
  std::vector<double> v(25);
  std::iota(v.begin(), v.end(), 1.0);
  EXPECT_EQ(percentile(v, 28.0), 7.0);
  EXPECT_EQ(percentile(v, 56.0), 14.0);
  EXPECT_EQ(percentile(v, 4.0), 1.0);
  EXPECT_EQ(percentile(v, 4.1), 2.0);
}

TEST(Statistics, UpperMedianTakesTheLargerMiddleValueInPlace) {
  std::vector<double> odd{5.0, -1.0, 3.0};
  EXPECT_EQ(upper_median_in_place(odd), 3.0);
  std::vector<double> even{4.0, 1.0, 3.0, 2.0};
  EXPECT_EQ(upper_median_in_place(even), 3.0);  // percentile(50) would give 2
  EXPECT_TRUE(std::isnan(upper_median_in_place(std::span<double>())));
}

TEST(Numbers, MaxOrNanIsNotMeasuredWhenEitherIs) {
  EXPECT_EQ(max_or_nan(0.4, 1.7), 1.7);
  EXPECT_EQ(max_or_nan(1.7, 0.4), 1.7);
  EXPECT_TRUE(std::isnan(max_or_nan(kNaN, 1.7)));
  EXPECT_TRUE(std::isnan(max_or_nan(1.7, kNaN)));
}

}  // namespace
}  // namespace hybridtrack
