#include "hybridtrack/registration/robust_registration.hpp"

#include <gtest/gtest.h>

#include "test_points.hpp"

namespace hybridtrack::registration {
namespace {

using testing::random_points;
using testing::random_pose;
using testing::transformed;

TEST(RegisterPointsRobust, RejectsExactlyTheOutliers) {
  std::mt19937_64 rng(21);
  const Pose T = random_pose(rng);
  const auto moving = random_points(rng, 40);
  auto fixed = transformed(T, moving, &rng, 0.2);
  const std::vector<std::size_t> corrupted{2, 9, 17, 18, 30, 39};
  for (const std::size_t i : corrupted) fixed[i] += Eigen::Vector3d(15.0, -10.0, 8.0);
  auto r = register_points_robust(moving, fixed);
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_TRUE(r->usable());
  EXPECT_EQ(r->rejected, corrupted);
  EXPECT_EQ(r->fit.pair_count, 34u);
  EXPECT_LT(translation_distance_mm(r->fit.T_fixed_moving, T), 0.3);
  EXPECT_LT(rotation_distance_deg(r->fit.T_fixed_moving, T), 0.3);
  EXPECT_NEAR(r->robust_sigma_mm, 0.2, 0.06);
  EXPECT_EQ(r->residuals_mm.size(), 40u);
  // The plain fit is pulled away by the same outliers.
  auto plain = register_points(moving, fixed);
  ASSERT_TRUE(plain);
  EXPECT_GT(translation_distance_mm(plain->T_fixed_moving, T), 1.0);
}

TEST(RegisterPointsRobust, KeepsAllPairsOfCleanData) {
  std::mt19937_64 rng(22);
  const Pose T = random_pose(rng);
  const auto moving = random_points(rng, 200);
  auto r = register_points_robust(moving, transformed(T, moving, &rng, 0.3));
  ASSERT_TRUE(r);
  // A 99.9 % cut rejects about 0.1 % of clean pairs.
  EXPECT_LE(r->rejected.size(), 2u);
}

TEST(RegisterPointsRobust, NoiseFreeWithOutliersIsExact) {
  std::mt19937_64 rng(23);
  const Pose T = random_pose(rng);
  const auto moving = random_points(rng, 8);  // small: every triple is tried
  auto fixed = transformed(T, moving);
  fixed[5] += Eigen::Vector3d(0, 0, 3.0);
  auto r = register_points_robust(moving, fixed);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->trials, 56u);
  EXPECT_EQ(r->rejected, std::vector<std::size_t>{5});
  EXPECT_LT(translation_distance_mm(r->fit.T_fixed_moving, T), 1e-9);
}

TEST(RegisterPointsRobust, SameSeedSameAnswer) {
  std::mt19937_64 rng(24);
  const Pose T = random_pose(rng);
  const auto moving = random_points(rng, 300);
  auto fixed = transformed(T, moving, &rng, 0.5);
  for (std::size_t i = 0; i < 300; i += 7) fixed[i] += Eigen::Vector3d(20, 0, 0);
  auto a = register_points_robust(moving, fixed);
  auto b = register_points_robust(moving, fixed);
  ASSERT_TRUE(a && b);
  EXPECT_EQ(a->rejected, b->rejected);
  EXPECT_EQ(a->fit.T_fixed_moving.matrix(), b->fit.T_fixed_moving.matrix());
}

TEST(RegisterPointsRobust, FixedThresholdIsUsed) {
  std::mt19937_64 rng(25);
  const Pose T = random_pose(rng);
  const auto moving = random_points(rng, 20);
  auto fixed = transformed(T, moving);
  fixed[0] += Eigen::Vector3d(0.5, 0, 0);  // small error: kept by a 1 mm threshold
  fixed[1] += Eigen::Vector3d(5.0, 0, 0);
  RobustRegistrationOptions options;
  options.inlier_threshold_mm = 1.0;
  auto r = register_points_robust(moving, fixed, options);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->rejected, std::vector<std::size_t>{1});
  EXPECT_DOUBLE_EQ(r->inlier_threshold_mm, 1.0);
}

TEST(RegisterPointsRobust, PassesInputErrorsThrough) {
  const std::vector<Eigen::Vector3d> collinear{{0, 0, 0}, {1, 1, 1}, {2, 2, 2}, {3, 3, 3}};
  auto r = register_points_robust(collinear, collinear);
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("collinear"), std::string::npos);
}

}  // namespace
}  // namespace hybridtrack::registration
