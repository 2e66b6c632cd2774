#include "hybridtrack/field/jitter_law_fit.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

namespace hybridtrack::field {
namespace {

TEST(JitterLawFit, RecoversTheRangeLawFromSpreadDwells) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> range(200.0, 450.0);
  std::normal_distribution<double> scatter(0.0, 0.1);  // 10 % scatter of each dwell's spread
  std::vector<double> r, sd, rot;
  for (int i = 0; i < 60; ++i) {
    r.push_back(range(rng));
    sd.push_back(0.2 * std::pow(r.back() / 300.0, 4.0) * std::exp(scatter(rng)));
    rot.push_back(std::sqrt(3.0) * 0.05 * std::pow(r.back() / 300.0, 3.0));
  }
  auto fit = fit_em_jitter_law(r, sd, rot);
  ASSERT_TRUE(fit) << fit.error().message;
  ASSERT_TRUE(fit->usable());
  EXPECT_TRUE(fit->exponent_fitted);
  EXPECT_NEAR(fit->law.exponent, 4.0, 0.3);
  const double at_ref = 0.2 * std::pow(fit->law.range_ref_mm / 300.0, 4.0);
  EXPECT_NEAR(fit->law.sigma_ref_mm / at_ref, 1.0, 0.05);
  EXPECT_NEAR(fit->law.orientation_sigma_ref_deg, 0.05 * std::pow(fit->law.range_ref_mm / 300.0, 3.0), 1e-9);
  EXPECT_NEAR(fit->log_residual_sd, 0.1, 0.03);
  EXPECT_EQ(fit->dwells, 60u);
}

TEST(JitterLawFit, ANarrowRangeKeepsThePhysicalExponent) {
  const std::vector<double> r = {300, 310, 305, 298, 302, 307, 301, 299, 303};
  const std::vector<double> sd(r.size(), 0.15);
  auto fit = fit_em_jitter_law(r, sd, {});
  ASSERT_TRUE(fit);
  EXPECT_TRUE(fit->usable());
  EXPECT_FALSE(fit->exponent_fitted);
  EXPECT_EQ(fit->law.exponent, 4.0);
  EXPECT_NEAR(fit->law.sigma_ref_mm, 0.15, 0.01);
}

TEST(JitterLawFit, TooFewDwellsIsNotUsableAndMismatchedInputFails) {
  auto one = fit_em_jitter_law(std::vector<double>{300.0}, std::vector<double>{0.1}, {});
  ASSERT_TRUE(one);
  EXPECT_FALSE(one->usable());
  EXPECT_FALSE(fit_em_jitter_law(std::vector<double>{300.0, 200.0}, std::vector<double>{0.1}, {}));
}

}  // namespace
}  // namespace hybridtrack::field
