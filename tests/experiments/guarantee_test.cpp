// The guarantee benchmark's invariant on one short seed of or-case: no Ok pose above the
// paper's 2 mm claim, none above its own bound by more than the margin, and the fused mode
// serves at least as many Ok poses as the paper's arbitration.
#include "hybridtrack/experiments/guarantee.hpp"

#include <gtest/gtest.h>

#include <filesystem>

#include "hybridtrack/sim/scenarios.hpp"
#include "hybridtrack/simdevices/scenario_calibration.hpp"
#include "support/or_case_calibration.hpp"

namespace hybridtrack::experiments {
namespace {

using hybridtrack::testing::or_case_calibration;

TEST(Guarantee, NoOkPoseBreaksTheClaimOrItsBoundOnOneSeed) {
  auto scene = sim::load_scenario("or-case");
  ASSERT_TRUE(scene.has_value());
  GuaranteeOptions o;
  o.seeds = {2};
  o.duration_s = 130.0;  // free-hand sweep, navigation with three occlusions
  o.bound_margin_mm = 0.5;
  auto report = run_guarantee(*scene, or_case_calibration(), o);
  ASSERT_TRUE(report.has_value()) << report.error().message;
  ASSERT_EQ(report->modes.size(), 2u);
  const ModeFigures& arbitration = report->modes[0];
  const ModeFigures& fused = report->modes[1];
  ASSERT_EQ(fused.mode, fusion::FusionMode::Fused);
  // 130 s at (144 + 50) frames per second, two tools.
  EXPECT_NEAR(static_cast<double>(fused.all.served), 130.0 * 194.0 * 2.0, 100.0);
  EXPECT_EQ(fused.all.served, arbitration.all.served);
  EXPECT_EQ(fused.all.ok_above_claim, 0u) << "max " << fused.all.ok_error_max_mm;
  EXPECT_EQ(fused.all.ok_above_bound, 0u);
  EXPECT_GT(fused.all.ok_share, 0.9);
  EXPECT_GT(fused.all.ok_share, arbitration.all.ok_share);
  // Occlusions are bridged by EM, below a millimetre on average.
  EXPECT_GT(fused.occluded.served, 1000u);
  EXPECT_GT(fused.occluded.ok_share, 0.8);
  EXPECT_LT(fused.occluded.ok_error_mean_mm, 1.0);
  ASSERT_EQ(fused.tools.size(), 2u);
  EXPECT_EQ(fused.tools[0].name, "Reference");
}

}  // namespace
}  // namespace hybridtrack::experiments
