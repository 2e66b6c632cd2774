#include "hybridtrack/registration/point_registration.hpp"

#include <cmath>
#include <limits>

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "test_points.hpp"

namespace hybridtrack::registration {
namespace {

using testing::random_points;
using testing::random_pose;
using testing::transformed;

TEST(RegisterPoints, RecoversRandomTransformsExactlyWithoutNoise) {
  std::mt19937_64 rng(11);
  for (int trial = 0; trial < 100; ++trial) {
    const Pose T = random_pose(rng);
    const std::size_t n = 3 + static_cast<std::size_t>(trial % 20);
    const auto moving = random_points(rng, n);
    const auto fixed = transformed(T, moving);
    auto r = register_points(moving, fixed);
    ASSERT_TRUE(r) << r.error().message;
    EXPECT_TRUE(r->usable());
    EXPECT_LT(translation_distance_mm(r->T_fixed_moving, T), 1e-9);
    EXPECT_LT(rotation_distance_rad(r->T_fixed_moving, T), 1e-9);
    EXPECT_LT(r->fre_rms_mm, 1e-9);
    // 3 points are coplanar: the SVD may pick the mirrored solution, which is corrected.
    if (n > 3) {
      EXPECT_FALSE(r->reflection_corrected);
    }
  }
}

TEST(RegisterPoints, CoplanarPointsAreFine) {
  std::mt19937_64 rng(12);
  auto moving = random_points(rng, 10);
  for (auto& p : moving) p.z() = 5.0;  // all in one plane: the reflection ambiguity case
  const Pose T = random_pose(rng);
  auto r = register_points(moving, transformed(T, moving));
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_LT(rotation_distance_rad(r->T_fixed_moving, T), 1e-9);
  EXPECT_GT(r->T_fixed_moving.rotation_matrix().determinant(), 0.0);
}

TEST(RegisterPoints, MatchesEigenUmeyamaOnNoisyData) {
  std::mt19937_64 rng(13);
  for (int trial = 0; trial < 50; ++trial) {
    const Pose T = random_pose(rng);
    const auto moving = random_points(rng, 30);
    const auto fixed = transformed(T, moving, &rng, 1.0);
    Eigen::Matrix3Xd src(3, moving.size()), dst(3, moving.size());
    for (std::size_t i = 0; i < moving.size(); ++i) {
      src.col(static_cast<Eigen::Index>(i)) = moving[i];
      dst.col(static_cast<Eigen::Index>(i)) = fixed[i];
    }
    for (const bool with_scale : {false, true}) {
      const Eigen::Matrix4d expected = Eigen::umeyama(src, dst, with_scale);
      RegistrationOptions options;
      options.estimate_scale = with_scale;
      auto r = register_points(moving, fixed, options);
      ASSERT_TRUE(r);
      Eigen::Matrix4d ours = r->T_fixed_moving.matrix();
      ours.topLeftCorner<3, 3>() *= r->scale;
      EXPECT_TRUE(ours.isApprox(expected, 1e-9)) << "scale " << with_scale << "\n" << ours << "\n" << expected;
    }
  }
}

TEST(RegisterPoints, RecoversScaleOfASimilarity) {
  std::mt19937_64 rng(14);
  const auto moving = random_points(rng, 12);
  const Pose T = random_pose(rng);
  std::vector<Eigen::Vector3d> fixed;
  fixed.reserve(moving.size());
  for (const auto& p : moving) fixed.push_back(T * (1.25 * p));
  RegistrationOptions options;
  options.estimate_scale = true;
  auto r = register_points(moving, fixed, options);
  ASSERT_TRUE(r);
  EXPECT_NEAR(r->scale, 1.25, 1e-12);
  EXPECT_LT(r->fre_rms_mm, 1e-9);
}

TEST(RegisterPoints, NeverReturnsAReflection) {
  // The fixed set is a mirror image of the moving set: the unconstrained SVD answer has
  // det = -1. The result must be a proper rotation, flagged, with a non-zero FRE.
  std::mt19937_64 rng(15);
  const auto moving = random_points(rng, 8);
  std::vector<Eigen::Vector3d> fixed;
  fixed.reserve(moving.size());
  for (const auto& p : moving) fixed.emplace_back(p.x(), p.y(), -p.z());
  auto r = register_points(moving, fixed);
  ASSERT_TRUE(r);
  EXPECT_TRUE(r->reflection_corrected);
  EXPECT_NEAR(r->T_fixed_moving.rotation_matrix().determinant(), 1.0, 1e-12);
  EXPECT_GT(r->fre_rms_mm, 1.0);
}

TEST(RegisterPoints, WeightsDownweightABadPair) {
  std::mt19937_64 rng(16);
  const Pose T = random_pose(rng);
  const auto moving = random_points(rng, 10);
  auto fixed = transformed(T, moving);
  fixed[3] += Eigen::Vector3d(50, 0, 0);
  std::vector<double> w(10, 1.0);
  w[3] = 0.0;
  RegistrationOptions options;
  options.weights = w;
  auto r = register_points(moving, fixed, options);
  ASSERT_TRUE(r);
  EXPECT_LT(translation_distance_mm(r->T_fixed_moving, T), 1e-9);
  EXPECT_NEAR(r->residuals_mm[3], 50.0, 1e-9);
  EXPECT_NEAR(r->max_residual_mm, 50.0, 1e-9);
}

TEST(RegisterPoints, RefusesDegenerateInputWithClearErrors) {
  const std::vector<Eigen::Vector3d> two{{0, 0, 0}, {1, 0, 0}};
  auto r2 = register_points(two, two);
  ASSERT_FALSE(r2);
  EXPECT_EQ(r2.error().code, ErrorCode::Degenerate);
  EXPECT_NE(r2.error().message.find("at least 3"), std::string::npos);

  const std::vector<Eigen::Vector3d> three{{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
  auto mismatch = register_points(three, two);
  ASSERT_FALSE(mismatch);
  EXPECT_NE(mismatch.error().message.find("3 moving, 2 fixed"), std::string::npos);

  const std::vector<Eigen::Vector3d> collinear{{0, 0, 0}, {10, 10, 10}, {20, 20, 20}, {-5, -5, -5}};
  auto c = register_points(collinear, collinear);
  ASSERT_FALSE(c);
  EXPECT_EQ(c.error().code, ErrorCode::Degenerate);
  EXPECT_NE(c.error().message.find("collinear"), std::string::npos);
  EXPECT_NE(c.error().message.find("singular values"), std::string::npos);

  const std::vector<Eigen::Vector3d> coincident(4, Eigen::Vector3d(7, 7, 7));
  auto k = register_points(coincident, coincident);
  ASSERT_FALSE(k);
  EXPECT_NE(k.error().message.find("coincide"), std::string::npos);

  auto with_nan = three;
  with_nan[1].y() = std::numeric_limits<double>::quiet_NaN();
  auto n = register_points(with_nan, three);
  ASSERT_FALSE(n);
  EXPECT_NE(n.error().message.find("pair 1"), std::string::npos);

  const std::vector<double> bad_weights{1.0, -1.0, 1.0};
  RegistrationOptions options;
  options.weights = bad_weights;
  EXPECT_FALSE(register_points(three, three, options));
  const std::vector<double> zero_weights{0.0, 0.0, 0.0};
  options.weights = zero_weights;
  EXPECT_FALSE(register_points(three, three, options));
  const std::vector<double> short_weights{1.0};
  options.weights = short_weights;
  EXPECT_FALSE(register_points(three, three, options));
}

TEST(RegisterPoints, FixedSetCollinearIsRefusedToo) {
  const std::vector<Eigen::Vector3d> moving{{0, 0, 0}, {10, 0, 0}, {0, 10, 0}, {0, 0, 10}};
  const std::vector<Eigen::Vector3d> fixed{{0, 0, 0}, {1, 1, 1}, {2, 2, 2}, {3, 3, 3}};
  auto r = register_points(moving, fixed);
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("fixed points are collinear"), std::string::npos);
}

// FRE and TRE statistics against the Fitzpatrick-West-Maurer predictions:
// E[FRE^2] = (1 - 2/N) FLE^2 and the predicted TRE at a target.
TEST(RegisterPoints, NoiseStatisticsMatchTheFrePrediction) {
  std::mt19937_64 rng(17);
  const double sigma = 0.5;  // per axis, on the fixed points
  const double fle = sigma * std::sqrt(3.0);
  const std::vector<Eigen::Vector3d> moving{{-60, -40, 0}, {70, -30, 10}, {10, 80, -20}, {-40, 50, 40},
                                            {30, 20, -60}, {0, -70, 50}};
  const Pose T = random_pose(rng);
  const Eigen::Vector3d target(150.0, 120.0, -90.0);  // well outside the fiducials
  double fre_sq = 0.0, tre_sq = 0.0, fle_est_sq = 0.0;
  double predicted_tre = 0.0;
  constexpr int kTrials = 4000;
  for (int t = 0; t < kTrials; ++t) {
    auto r = register_points(moving, transformed(T, moving, &rng, sigma));
    ASSERT_TRUE(r);
    fre_sq += r->fre_rms_mm * r->fre_rms_mm;
    fle_est_sq += r->estimated_fle_rms_mm() * r->estimated_fle_rms_mm();
    tre_sq += ((r->T_fixed_moving * target) - (T * target)).squaredNorm();
    predicted_tre = r->predicted_tre_mm(target, fle);  // depends only on the configuration
  }
  const double n = static_cast<double>(moving.size());
  EXPECT_NEAR(std::sqrt(fre_sq / kTrials), fle * std::sqrt(1.0 - 2.0 / n), 0.02 * fle);
  EXPECT_NEAR(std::sqrt(fle_est_sq / kTrials), fle, 0.02 * fle);
  // The FWM formula is first order; with 4000 trials the RMS TRE agrees within 5 %.
  EXPECT_NEAR(std::sqrt(tre_sq / kTrials), predicted_tre, 0.05 * predicted_tre);
  // At the centroid the prediction reduces to FLE / sqrt(N).
  auto r = register_points(moving, transformed(T, moving));
  ASSERT_TRUE(r);
  EXPECT_NEAR(r->predicted_tre_mm(r->centroid_moving, fle), fle / std::sqrt(n), 1e-12);
}

TEST(RegistrationResiduals, KnownAnswer) {
  const std::vector<Eigen::Vector3d> moving{{0, 0, 0}, {1, 0, 0}};
  const std::vector<Eigen::Vector3d> fixed{{0, 0, 3}, {1, 4, 0}};
  const auto r = registration_residuals(moving, fixed, Pose::identity());
  ASSERT_EQ(r.size(), 2u);
  EXPECT_DOUBLE_EQ(r[0], 3.0);
  EXPECT_DOUBLE_EQ(r[1], 4.0);
}

}  // namespace
}  // namespace hybridtrack::registration
