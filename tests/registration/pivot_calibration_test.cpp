#include "hybridtrack/registration/pivot_calibration.hpp"

#include <cmath>
#include <random>

#include <gtest/gtest.h>

namespace hybridtrack::registration {
namespace {

const Eigen::Vector3d kTip(3.0, -2.0, 155.0);         // tool frame, mm
const Eigen::Vector3d kPivot(-40.0, 25.0, -1300.0);  // tracker frame, mm

/// Poses of a tool pivoting about kPivot, swept by up to `max_deg` about x and y and
/// spun freely about its axis, with isotropic noise on the translation.
std::vector<Pose> pivot_poses(std::mt19937_64& rng, std::size_t n, double max_deg, double sigma_mm) {
  std::uniform_real_distribution<double> sweep(-deg_to_rad(max_deg), deg_to_rad(max_deg));
  std::uniform_real_distribution<double> spin(-3.0, 3.0);
  std::normal_distribution<double> noise(0.0, sigma_mm > 0 ? sigma_mm : 1.0);
  std::vector<Pose> out;
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Quaterniond q = Eigen::AngleAxisd(sweep(rng), Eigen::Vector3d::UnitX()) *
                                 Eigen::AngleAxisd(sweep(rng), Eigen::Vector3d::UnitY()) *
                                 Eigen::AngleAxisd(spin(rng), Eigen::Vector3d::UnitZ());
    Eigen::Vector3d t = kPivot - q * kTip;
    if (sigma_mm > 0) t += Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
    out.push_back(*Pose::from_quaternion(q, t));
  }
  return out;
}

TEST(PivotCalibration, ExactWithoutNoiseInBothModes) {
  std::mt19937_64 rng(31);
  const auto poses = pivot_poses(rng, 50, 30.0, 0.0);
  for (const bool robust : {false, true}) {
    PivotOptions options;
    options.robust = robust;
    auto r = calibrate_pivot(poses, options);
    ASSERT_TRUE(r) << r.error().message;
    EXPECT_TRUE(r->usable()) << r->degeneracy();
    EXPECT_LT((r->p_tip_in_tool - kTip).norm(), 1e-8);
    EXPECT_LT((r->p_pivot_in_tracker - kPivot).norm(), 1e-8);
    EXPECT_LT(r->rms_mm, 1e-8);
    EXPECT_TRUE(r->rejected.empty());
  }
}

TEST(PivotCalibration, ResidualsAndTipUncertaintyMatchTheNoise) {
  const double sigma = 0.25;
  std::mt19937_64 rng(32);
  std::vector<Eigen::Vector3d> tips;
  Eigen::Vector3d reported_sd = Eigen::Vector3d::Zero();
  for (int trial = 0; trial < 300; ++trial) {
    PivotOptions options;
    options.robust = false;
    auto r = calibrate_pivot(pivot_poses(rng, 60, 30.0, sigma), options);
    ASSERT_TRUE(r);
    tips.push_back(r->p_tip_in_tool);
    reported_sd += r->tip_sd_mm / 300.0;
    // The 3-D residual RMS of isotropic noise is sigma * sqrt(3) less the fitted dof.
    EXPECT_NEAR(r->rms_mm, sigma * std::sqrt(3.0 * (1.0 - 2.0 / 60.0)), 0.25 * sigma * std::sqrt(3.0));
  }
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& t : tips) mean += t / static_cast<double>(tips.size());
  Eigen::Vector3d var = Eigen::Vector3d::Zero();
  for (const auto& t : tips) var += (t - mean).cwiseAbs2() / static_cast<double>(tips.size() - 1);
  const Eigen::Vector3d empirical_sd = var.cwiseSqrt();
  for (int k = 0; k < 3; ++k) {
    EXPECT_NEAR(reported_sd(k), empirical_sd(k), 0.15 * empirical_sd(k)) << "axis " << k;
  }
  EXPECT_LT((mean - kTip).norm(), 0.1);
}

TEST(PivotCalibration, RobustModeRejectsOutliersThatBiasPlainLeastSquares) {
  std::mt19937_64 rng(33);
  auto poses = pivot_poses(rng, 200, 30.0, 0.2);
  std::vector<std::size_t> corrupted;
  for (std::size_t i = 5; i < 200; i += 10) {
    poses[i] = *Pose::from_quaternion(poses[i].rotation(), poses[i].translation() + Eigen::Vector3d(12, -8, 20));
    corrupted.push_back(i);
  }
  auto robust = calibrate_pivot(poses);
  ASSERT_TRUE(robust) << robust.error().message;
  EXPECT_EQ(robust->rejected, corrupted);
  EXPECT_LT((robust->p_tip_in_tool - kTip).norm(), 0.3);
  EXPECT_LT(robust->rms_mm, 0.5);
  PivotOptions plain_options;
  plain_options.robust = false;
  auto plain = calibrate_pivot(poses, plain_options);
  ASSERT_TRUE(plain);
  EXPECT_TRUE(plain->rejected.empty());
  EXPECT_GT(plain->rms_mm, 3.0 * robust->rms_mm);
}

TEST(PivotCalibration, NoRotationIsAnError) {
  std::vector<Pose> same(10, *Pose::from_rotation_vector(Eigen::Vector3d(0.1, 0.2, 0.3), Eigen::Vector3d(1, 2, 3)));
  auto r = calibrate_pivot(same);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, ErrorCode::Degenerate);
  EXPECT_NE(r.error().message.find("too little rotation"), std::string::npos);
}

TEST(PivotCalibration, RotationAboutOneAxisOnlyIsAnError) {
  // Spinning the tool about one fixed axis leaves the tip offset along that axis unknown.
  std::vector<Pose> poses;
  for (int i = 0; i < 20; ++i) {
    const Eigen::Quaterniond q(Eigen::AngleAxisd(0.3 * i, Eigen::Vector3d::UnitZ()));
    poses.push_back(*Pose::from_quaternion(q, kPivot - q * kTip));
  }
  auto r = calibrate_pivot(poses, PivotOptions{.robust = false});
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("too little rotation"), std::string::npos);
}

TEST(PivotCalibration, SmallSweepIsReportedAsNotUsable) {
  std::mt19937_64 rng(34);
  std::vector<Pose> poses;
  std::uniform_real_distribution<double> sweep(-deg_to_rad(1.0), deg_to_rad(1.0));
  for (int i = 0; i < 50; ++i) {
    const Eigen::Quaterniond q = Eigen::AngleAxisd(sweep(rng), Eigen::Vector3d::UnitX()) *
                                 Eigen::AngleAxisd(sweep(rng), Eigen::Vector3d::UnitY());
    poses.push_back(*Pose::from_quaternion(q, kPivot - q * kTip));
  }
  auto r = calibrate_pivot(poses, PivotOptions{.robust = false});
  ASSERT_TRUE(r);
  EXPECT_FALSE(r->usable());
  EXPECT_GT(r->condition_number, 50.0);
  EXPECT_NE(r->degeneracy().find("too little rotation"), std::string::npos);
  EXPECT_LT(r->rotation_spread_deg, 2.0);
}

TEST(PivotCalibration, ATipThatWandersIsNotUsable) {
  // The tool rotates enough, but its tip slides over 100 mm instead of staying in a divot.
  std::mt19937_64 rng(35);
  auto poses = pivot_poses(rng, 100, 30.0, 0.0);
  std::uniform_real_distribution<double> slide(-50.0, 50.0);
  for (auto& p : poses) {
    p = *Pose::from_quaternion(p.rotation(), p.translation() + Eigen::Vector3d(slide(rng), slide(rng), 0.0));
  }
  auto r = calibrate_pivot(poses, PivotOptions{.robust = false});
  ASSERT_TRUE(r);
  EXPECT_GT(r->rms_mm, 5.0);
  EXPECT_FALSE(r->usable());
  EXPECT_NE(r->degeneracy().find("did not stay in one place"), std::string::npos) << r->degeneracy();
  // A looser limit accepts the same data: the limit is the caller's.
  auto loose = calibrate_pivot(poses, PivotOptions{.robust = false, .max_rms_mm = 1000.0});
  ASSERT_TRUE(loose);
  EXPECT_TRUE(loose->usable());
}

TEST(PivotCalibration, TooFewPoses) {
  std::vector<Pose> two(2);
  auto r = calibrate_pivot(two);
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("at least 3 poses, got 2"), std::string::npos);
}

}  // namespace
}  // namespace hybridtrack::registration
