#include "hybridtrack/core/pose.hpp"

#include <cmath>
#include <limits>
#include <random>

#include <gtest/gtest.h>

namespace hybridtrack {
namespace {

Pose random_pose(std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::uniform_real_distribution<double> t(-500.0, 500.0);
  Eigen::Quaterniond q(u(rng), u(rng), u(rng), u(rng));
  q.normalize();
  return *Pose::from_quaternion(q, Eigen::Vector3d(t(rng), t(rng), t(rng)));
}

TEST(Pose, DefaultIsIdentity) {
  const Pose p;
  EXPECT_TRUE(p.matrix().isApprox(Eigen::Matrix4d::Identity()));
  EXPECT_EQ(p.translation(), Eigen::Vector3d::Zero());
}

TEST(Pose, FromMatrixRoundTrip) {
  std::mt19937_64 rng(1);
  for (int i = 0; i < 200; ++i) {
    const Pose p = random_pose(rng);
    auto back = Pose::from_matrix(p.matrix());
    ASSERT_TRUE(back.has_value()) << back.error().message;
    EXPECT_LT(translation_distance_mm(p, *back), 1e-9);
    EXPECT_LT(rotation_distance_rad(p, *back), 1e-9);
  }
}

TEST(Pose, QuaternionIsCanonicalWithNonNegativeW) {
  const Eigen::Quaterniond q(-0.5, 0.5, -0.5, 0.5);
  auto p = Pose::from_quaternion(q, Eigen::Vector3d::Zero());
  ASSERT_TRUE(p);
  EXPECT_GE(p->rotation().w(), 0.0);
  EXPECT_NEAR(rotation_distance_rad(*p, *Pose::from_quaternion(q.conjugate().conjugate(), Eigen::Vector3d::Zero())),
              0.0, 1e-12);
}

TEST(Pose, RejectsNaNAndInf) {
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  T(0, 3) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_FALSE(Pose::from_matrix(T));
  T(0, 3) = std::numeric_limits<double>::infinity();
  auto r = Pose::from_matrix(T);
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("NaN or Inf"), std::string::npos);
  EXPECT_FALSE(Pose::from_quaternion(Eigen::Quaterniond(std::nan(""), 0, 0, 0), Eigen::Vector3d::Zero()));
  EXPECT_FALSE(Pose::from_rotation_vector(Eigen::Vector3d(0, std::nan(""), 0), Eigen::Vector3d::Zero()));
}

TEST(Pose, RejectsNonOrthonormalAndReflection) {
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  T(0, 0) = 1.01;
  auto scaled = Pose::from_matrix(T);
  ASSERT_FALSE(scaled);
  EXPECT_NE(scaled.error().message.find("not orthonormal"), std::string::npos);

  T = Eigen::Matrix4d::Identity();
  T(2, 2) = -1.0;  // a mirror: orthonormal but det = -1
  auto mirror = Pose::from_matrix(T);
  ASSERT_FALSE(mirror);
  EXPECT_NE(mirror.error().message.find("reflection"), std::string::npos);

  T = Eigen::Matrix4d::Identity();
  T(3, 0) = 0.5;  // projective last row
  auto projective = Pose::from_matrix(T);
  ASSERT_FALSE(projective);
  EXPECT_NE(projective.error().message.find("last row"), std::string::npos);
}

TEST(Pose, ToleranceAcceptsFewDigitsAndReorthonormalises) {
  // A rotation printed with 4 decimals, as in real tracker logs.
  const Eigen::Quaterniond q(0.7099, -0.6942, -0.1179, 0.0);
  EXPECT_FALSE(Pose::from_quaternion(q, Eigen::Vector3d::Zero()));  // strict default
  auto p = Pose::from_quaternion(q, Eigen::Vector3d::Zero(), kTextRotationTolerance);
  ASSERT_TRUE(p);
  EXPECT_NEAR(p->rotation().norm(), 1.0, 1e-15);
  const Eigen::Matrix3d R = p->rotation_matrix();
  EXPECT_LT((R.transpose() * R - Eigen::Matrix3d::Identity()).norm(), 1e-14);
}

TEST(Pose, CompositionAndInverseProperties) {
  std::mt19937_64 rng(2);
  for (int i = 0; i < 200; ++i) {
    const Pose a = random_pose(rng), b = random_pose(rng), c = random_pose(rng);
    const Pose ab_c = (a * b) * c, a_bc = a * (b * c);
    EXPECT_LT(translation_distance_mm(ab_c, a_bc), 1e-9);
    EXPECT_LT(rotation_distance_rad(ab_c, a_bc), 1e-9);
    const Pose id = a * a.inverse();
    EXPECT_LT(id.translation().norm(), 1e-9);
    EXPECT_LT(rotation_distance_rad(id, Pose::identity()), 1e-9);
    // Matrix product agrees with pose composition; point mapping agrees with the matrix.
    EXPECT_TRUE((a.matrix() * b.matrix()).isApprox((a * b).matrix(), 1e-12));
    const Eigen::Vector3d p(3.0, -4.0, 12.0);
    EXPECT_TRUE((a.matrix() * p.homogeneous()).head<3>().isApprox(a * p, 1e-12));
  }
}

TEST(Pose, RotationVectorRoundTripIncludingNearIdentity) {
  for (const double angle : {0.0, 1e-14, 1e-8, 1e-3, 0.5, 3.0}) {
    const Eigen::Vector3d rv = angle * Eigen::Vector3d(1, -2, 2).normalized();
    auto p = Pose::from_rotation_vector(rv, Eigen::Vector3d::Zero());
    ASSERT_TRUE(p);
    EXPECT_LT((p->rotation_vector() - rv).norm(), 1e-12) << "angle " << angle;
  }
}

TEST(Pose, DistancesKnownAnswers) {
  const Pose a = *Pose::from_rotation_vector(Eigen::Vector3d::Zero(), Eigen::Vector3d(1, 2, 3));
  const Pose b = *Pose::from_rotation_vector(Eigen::Vector3d(0, 0, deg_to_rad(30.0)), Eigen::Vector3d(4, 6, 3));
  EXPECT_DOUBLE_EQ(translation_distance_mm(a, b), 5.0);
  EXPECT_NEAR(rotation_distance_deg(a, b), 30.0, 1e-12);
  // Near pi the atan2 form stays exact and symmetric.
  const Pose c = *Pose::from_rotation_vector(Eigen::Vector3d(deg_to_rad(179.9), 0, 0), Eigen::Vector3d::Zero());
  EXPECT_NEAR(rotation_distance_deg(Pose::identity(), c), 179.9, 1e-9);
  EXPECT_NEAR(rotation_distance_deg(c, Pose::identity()), 179.9, 1e-9);
}

TEST(Pose, InterpolationEndpointsMidpointAndShortArc) {
  const Pose a = *Pose::from_rotation_vector(Eigen::Vector3d(0, 0, 0.2), Eigen::Vector3d(0, 0, 0));
  const Pose b = *Pose::from_rotation_vector(Eigen::Vector3d(0, 0, 1.0), Eigen::Vector3d(10, -20, 30));
  EXPECT_LT(rotation_distance_rad(interpolate(a, b, 0.0), a), 1e-12);
  EXPECT_LT(rotation_distance_rad(interpolate(a, b, 1.0), b), 1e-12);
  const Pose mid = interpolate(a, b, 0.5);
  EXPECT_NEAR(mid.rotation_vector().z(), 0.6, 1e-12);
  EXPECT_TRUE(mid.translation().isApprox(Eigen::Vector3d(5, -10, 15)));
  // The same rotation with the opposite quaternion sign takes the short arc.
  const Pose c = *Pose::from_rotation_vector(Eigen::Vector3d(0, 0, deg_to_rad(170)), Eigen::Vector3d::Zero());
  const Pose d = *Pose::from_rotation_vector(Eigen::Vector3d(0, 0, deg_to_rad(-170)), Eigen::Vector3d::Zero());
  EXPECT_NEAR(rotation_distance_deg(interpolate(c, d, 0.5), c), 10.0, 1e-9);
}

}  // namespace
}  // namespace hybridtrack
