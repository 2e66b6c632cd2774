#include "hybridtrack/registration/hand_eye.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

namespace hybridtrack::registration {
namespace {

/// Sensor in the marker frame (X) and EM frame in the optical frame (Y) of the synthetic tool.
Pose true_X() {
  return *Pose::from_rotation_vector(Eigen::Vector3d(0.4, -1.1, 0.7), Eigen::Vector3d(35, -20, 55));
}
Pose true_Y() {
  return *Pose::from_rotation_vector(Eigen::Vector3d(-2.0, 0.5, 1.2), Eigen::Vector3d(-250, 400, -1350));
}

Eigen::Vector3d gaussian3(std::mt19937_64& rng, double sigma) {
  if (sigma <= 0.0) return Eigen::Vector3d::Zero();
  std::normal_distribution<double> n(0.0, sigma);
  return Eigen::Vector3d(n(rng), n(rng), n(rng));
}

/// The pose with isotropic noise: translation sigma_mm per axis (tracker frame) and a rotation
/// increment of sigma_deg per axis (body frame, so it moves the body's points, not its origin).
Pose noisy(const Pose& T, std::mt19937_64& rng, double sigma_mm, double sigma_deg) {
  const Eigen::Vector3d w = gaussian3(rng, deg_to_rad(sigma_deg));
  const Eigen::Quaterniond dq =
      w.norm() > 0.0 ? Eigen::Quaterniond(Eigen::AngleAxisd(w.norm(), w.normalized())) : Eigen::Quaterniond::Identity();
  return *Pose::from_quaternion((T.rotation() * dq).normalized(), T.translation() + gaussian3(rng, sigma_mm));
}

struct PoseSet {
  std::vector<Pose> T_opt_marker;
  std::vector<Pose> T_em_sensor;
};

/// n static poses of the tool: rotations up to max_deg about each axis of the marker (or only about
/// its z axis), positions within +-150 mm of a point 1.5 m in front of the camera. B = Y^-1 A X.
PoseSet tool_poses(std::mt19937_64& rng, std::size_t n, double max_deg, double sigma_mm, double sigma_deg,
                   bool z_axis_only = false) {
  std::uniform_real_distribution<double> angle(-deg_to_rad(max_deg), deg_to_rad(max_deg));
  std::uniform_real_distribution<double> pos(-150.0, 150.0);
  const Eigen::Quaterniond base(Eigen::AngleAxisd(0.3, Eigen::Vector3d(1, 2, 3).normalized()));
  PoseSet out;
  for (std::size_t i = 0; i < n; ++i) {
    Eigen::Quaterniond q;
    if (z_axis_only) {
      q = base * Eigen::AngleAxisd(angle(rng), Eigen::Vector3d::UnitZ());
    } else {
      q = base * Eigen::AngleAxisd(angle(rng), Eigen::Vector3d::UnitX()) *
          Eigen::AngleAxisd(angle(rng), Eigen::Vector3d::UnitY()) *
          Eigen::AngleAxisd(angle(rng), Eigen::Vector3d::UnitZ());
    }
    const Pose A = *Pose::from_quaternion(q, Eigen::Vector3d(pos(rng), pos(rng), -1500.0 + pos(rng)));
    const Pose B = true_Y().inverse() * A * true_X();
    out.T_opt_marker.push_back(noisy(A, rng, sigma_mm, sigma_deg));
    out.T_em_sensor.push_back(noisy(B, rng, sigma_mm, sigma_deg));
  }
  return out;
}

TEST(HandEye, ExactRecoveryWithoutNoiseInAllModes) {
  std::mt19937_64 rng(41);
  const PoseSet set = tool_poses(rng, 12, 40.0, 0.0, 0.0);
  for (const bool robust : {false, true}) {
    for (const bool refine : {false, true}) {
      HandEyeOptions options;
      options.robust = robust;
      options.refine = refine;
      auto r = solve_hand_eye(set.T_opt_marker, set.T_em_sensor, options);
      ASSERT_TRUE(r) << r.error().message;
      SCOPED_TRACE(::testing::Message() << "robust " << robust << " refine " << refine);
      EXPECT_TRUE(r->usable()) << r->degeneracy();
      EXPECT_LT(translation_distance_mm(r->T_marker_sensor, true_X()), 1e-9);
      EXPECT_LT(rotation_distance_rad(r->T_marker_sensor, true_X()), 1e-9);
      EXPECT_LT(translation_distance_mm(r->T_opt_em, true_Y()), 1e-9);
      EXPECT_LT(rotation_distance_rad(r->T_opt_em, true_Y()), 1e-9);
      EXPECT_LT(r->position_residual_max_mm, 1e-9);
      EXPECT_TRUE(r->rejected.empty());
      ASSERT_EQ(r->position_residuals_mm.size(), 12u);
      ASSERT_EQ(r->rotation_residuals_deg.size(), 12u);
      EXPECT_LT(*std::max_element(r->rotation_residuals_deg.begin(), r->rotation_residuals_deg.end()), 1e-9);
      EXPECT_EQ(r->iterations > 0, refine);
    }
  }
}

TEST(HandEye, NoisyPosesGiveErrorsAndResidualsConsistentWithTheNoise) {
  const double sigma_mm = 0.2;
  const double sigma_deg = 0.1;
  const std::size_t n = 50;
  // Position residual at the sensor origin: translation noise of A and B (sigma each per axis) plus the
  // A rotation noise moving the sensor origin at |t_X| from the marker origin (2/3 of it per axis on
  // average). Its norm's median is that of a chi-3 distribution, 1.5382 per-axis sigmas.
  const double lever = true_X().translation().norm();
  const double axis_sigma =
      std::sqrt(2.0 * sigma_mm * sigma_mm + 2.0 / 3.0 * std::pow(deg_to_rad(sigma_deg) * lever, 2.0));
  const double expected_median = 1.5382 * axis_sigma;
  std::mt19937_64 rng(42);
  double sum_sq_tX = 0.0, sum_sq_tY = 0.0, sum_sq_rX = 0.0, sum_sq_rY = 0.0, sum_median = 0.0;
  const int trials = 20;
  for (int trial = 0; trial < trials; ++trial) {
    const PoseSet set = tool_poses(rng, n, 40.0, sigma_mm, sigma_deg);
    HandEyeOptions options;
    options.robust = false;
    auto r = solve_hand_eye(set.T_opt_marker, set.T_em_sensor, options);
    ASSERT_TRUE(r) << r.error().message;
    EXPECT_TRUE(r->usable()) << r->degeneracy();
    EXPECT_TRUE(r->converged);
    EXPECT_NEAR(r->position_residual_median_mm, expected_median, 0.3 * expected_median);
    sum_median += r->position_residual_median_mm / trials;
    sum_sq_tX += std::pow(translation_distance_mm(r->T_marker_sensor, true_X()), 2.0) / trials;
    // Y's translation (the EM origin, 1.5 m from the data) carries the rotation error times that lever;
    // what the tool sees is Y's error at the centre of the working volume.
    const Eigen::Vector3d centre_in_em = true_Y().inverse() * Eigen::Vector3d(0, 0, -1500);
    sum_sq_tY += (r->T_opt_em * centre_in_em - true_Y() * centre_in_em).squaredNorm() / trials;
    sum_sq_rX += std::pow(rotation_distance_deg(r->T_marker_sensor, true_X()), 2.0) / trials;
    sum_sq_rY += std::pow(rotation_distance_deg(r->T_opt_em, true_Y()), 2.0) / trials;
  }
  EXPECT_NEAR(sum_median, expected_median, 0.1 * expected_median);
  // Errors of 50 poses average the noise down. Rotations: each row measures R_X (and R_Y) with the
  // 3-D rotation noise of A and B, sqrt(2 * 3) sigma_deg, so the RMS error is about that / sqrt(n).
  const double rms_tX = std::sqrt(sum_sq_tX), rms_tY = std::sqrt(sum_sq_tY);
  const double rms_rX = std::sqrt(sum_sq_rX), rms_rY = std::sqrt(sum_sq_rY);
  const double expected_rotation_deg = std::sqrt(6.0) * sigma_deg / std::sqrt(static_cast<double>(n));
  EXPECT_NEAR(rms_rX, expected_rotation_deg, 0.5 * expected_rotation_deg) << "X rotation RMS error (deg)";
  EXPECT_NEAR(rms_rY, expected_rotation_deg, 0.5 * expected_rotation_deg) << "Y rotation RMS error (deg)";
  // Translations: the per-axis residual sigma over sqrt(n), amplified by the geometry: t_X is seen only
  // through rotations of +-40 deg, and an error of t_X moves Y's translation along with it (measured
  // ~2.7x). Well below the per-pose noise and not zero.
  const double averaged_mm = std::sqrt(3.0) * axis_sigma / std::sqrt(static_cast<double>(n));
  EXPECT_LT(rms_tX, 4.0 * averaged_mm) << "X translation RMS error (mm)";
  EXPECT_LT(rms_tY, 4.0 * averaged_mm) << "Y RMS error at the workspace centre (mm)";
  EXPECT_GT(rms_tX, 0.2 * averaged_mm);
  EXPECT_GT(rms_tY, 0.2 * averaged_mm);
  RecordProperty("rms_tX_mm", std::to_string(rms_tX));
  RecordProperty("rms_tY_mm", std::to_string(rms_tY));
  RecordProperty("rms_rX_deg", std::to_string(rms_rX));
  RecordProperty("rms_rY_deg", std::to_string(rms_rY));
  std::printf(
      "noisy hand-eye (%d x %zu poses, 0.2 mm / 0.1 deg): RMS error X %.3f mm %.4f deg, Y %.3f mm (at the workspace "
      "centre) %.4f deg; "
      "residual median %.3f mm (expected %.3f)\n",
      trials, n, rms_tX, rms_rX, rms_tY, rms_rY, sum_median, expected_median);
}

TEST(HandEye, RefinementLowersTheCostOfTheClosedForm) {
  // The closed form fits rotations alone first; the refinement fits both jointly, so its residuals at
  // the lever points are no larger. Compare the rotation residuals, which the closed form ignores in its
  // translation step.
  std::mt19937_64 rng(43);
  const PoseSet set = tool_poses(rng, 40, 40.0, 0.5, 0.3);
  HandEyeOptions closed;
  closed.robust = false;
  closed.refine = false;
  HandEyeOptions refined = closed;
  refined.refine = true;
  auto a = solve_hand_eye(set.T_opt_marker, set.T_em_sensor, closed);
  auto b = solve_hand_eye(set.T_opt_marker, set.T_em_sensor, refined);
  ASSERT_TRUE(a && b);
  const auto cost = [&](const HandEyeReport& r) {
    double c = 0.0;
    for (std::size_t i = 0; i < set.T_opt_marker.size(); ++i) {
      for (const Eigen::Vector3d& p : {Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(100, 0, 0), Eigen::Vector3d(0, 100, 0),
                                       Eigen::Vector3d(0, 0, 100)}) {
        c += (set.T_opt_marker[i] * (r.T_marker_sensor * p) - r.T_opt_em * (set.T_em_sensor[i] * p)).squaredNorm();
      }
    }
    return c;
  };
  EXPECT_LT(cost(*b), cost(*a));
  EXPECT_GT(b->iterations, 0);
  EXPECT_TRUE(b->converged);
}

TEST(HandEye, RobustModeRejectsOutlierRowsAndPlainModeDoesNot) {
  std::mt19937_64 rng(44);
  PoseSet set = tool_poses(rng, 60, 40.0, 0.2, 0.1);
  std::vector<std::size_t> corrupted;
  for (std::size_t i = 3; i < 60; i += 10) {
    Pose& A = set.T_opt_marker[i];
    Pose& B = set.T_em_sensor[i];
    switch ((i / 10) % 3) {
      case 0:  // EM position jump (distortion)
        B = *Pose::from_quaternion(B.rotation(), B.translation() + Eigen::Vector3d(6, -9, 12));
        break;
      case 1:  // optical orientation error: moves the sensor origin through the lever t_X
        A = A * *Pose::from_rotation_vector(Eigen::Vector3d(deg_to_rad(4.0), 0, 0), Eigen::Vector3d::Zero());
        break;
      default:  // EM orientation error only: shows in the rotation residual, not at the sensor origin
        B = B * *Pose::from_rotation_vector(Eigen::Vector3d(0, deg_to_rad(3.0), 0), Eigen::Vector3d::Zero());
        break;
    }
    corrupted.push_back(i);
  }
  auto robust = solve_hand_eye(set.T_opt_marker, set.T_em_sensor);
  ASSERT_TRUE(robust) << robust.error().message;
  EXPECT_TRUE(robust->usable()) << robust->degeneracy();
  for (const std::size_t i : corrupted) {
    EXPECT_TRUE(std::binary_search(robust->rejected.begin(), robust->rejected.end(), i)) << "row " << i;
  }
  // A 99.9 % cut on two residuals of 54 clean rows rarely rejects one; more than two would be a defect.
  EXPECT_LE(robust->rejected.size(), corrupted.size() + 2);
  EXPECT_LT(translation_distance_mm(robust->T_marker_sensor, true_X()), 0.3);
  EXPECT_LT(translation_distance_mm(robust->T_opt_em, true_Y()), 0.3);
  EXPECT_LT(rotation_distance_deg(robust->T_opt_em, true_Y()), 0.05);

  HandEyeOptions plain_options;
  plain_options.robust = false;
  auto plain = solve_hand_eye(set.T_opt_marker, set.T_em_sensor, plain_options);
  ASSERT_TRUE(plain);
  EXPECT_TRUE(plain->rejected.empty());
  EXPECT_GT(plain->position_residual_rms_mm, 2.0 * robust->position_residual_rms_mm);
  EXPECT_GT(translation_distance_mm(plain->T_opt_em, true_Y()),
            2.0 * translation_distance_mm(robust->T_opt_em, true_Y()));
  // The plain residuals point at the corrupted rows.
  for (const std::size_t i : corrupted) {
    EXPECT_TRUE(plain->position_residuals_mm[i] > 3.0 || plain->rotation_residuals_deg[i] > 1.0) << "row " << i;
  }
}

TEST(HandEye, FewerThanThreePosesIsAnError) {
  std::mt19937_64 rng(45);
  const PoseSet set = tool_poses(rng, 1, 40.0, 0.0, 0.0);
  auto r = solve_hand_eye(set.T_opt_marker, set.T_em_sensor);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, ErrorCode::Degenerate);
  EXPECT_NE(r.error().message.find("at least 3 poses, got 1"), std::string::npos) << r.error().message;
}

TEST(HandEye, MismatchedCountsAreAnError) {
  std::mt19937_64 rng(46);
  const PoseSet set = tool_poses(rng, 10, 40.0, 0.0, 0.0);
  auto r = solve_hand_eye(set.T_opt_marker, std::span<const Pose>(set.T_em_sensor).first(9));
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, ErrorCode::InvalidArgument);
  EXPECT_NE(r.error().message.find("10 optical, 9 EM"), std::string::npos) << r.error().message;
}

TEST(HandEye, IdenticalRotationsAreAnErrorWithoutNoiseAndNotUsableWithNoise) {
  std::mt19937_64 rng(47);
  const PoseSet exact = tool_poses(rng, 20, 0.0, 0.0, 0.0);  // translations vary, the rotation does not
  for (const bool robust : {false, true}) {
    HandEyeOptions options;
    options.robust = robust;
    auto r = solve_hand_eye(exact.T_opt_marker, exact.T_em_sensor, options);
    ASSERT_FALSE(r) << "robust " << robust;
    EXPECT_EQ(r.error().code, ErrorCode::Degenerate);
    EXPECT_NE(r.error().message.find("do not determine X and Y"), std::string::npos) << r.error().message;
  }
  const PoseSet noisy_set = tool_poses(rng, 20, 0.0, 0.2, 0.1);
  auto r = solve_hand_eye(noisy_set.T_opt_marker, noisy_set.T_em_sensor, HandEyeOptions{.robust = false});
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_FALSE(r->usable());
  EXPECT_LT(r->rotation_spread_deg, 1.0);
  EXPECT_NE(r->degeneracy().find("too little rotation"), std::string::npos) << r->degeneracy();
}

TEST(HandEye, SmallRotationsAreNotUsable) {
  std::mt19937_64 rng(48);
  const PoseSet set = tool_poses(rng, 30, 1.5, 0.2, 0.1);
  auto r = solve_hand_eye(set.T_opt_marker, set.T_em_sensor, HandEyeOptions{.robust = false});
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_FALSE(r->usable());
  EXPECT_LT(r->rotation_spread_deg, 5.0);
  EXPECT_NE(r->degeneracy().find("too little rotation"), std::string::npos) << r->degeneracy();
}

TEST(HandEye, RotationsAboutOneAxisAreAnErrorWithoutNoiseAndNotUsableWithNoise) {
  std::mt19937_64 rng(49);
  const PoseSet exact = tool_poses(rng, 20, 60.0, 0.0, 0.0, /*z_axis_only=*/true);
  auto e = solve_hand_eye(exact.T_opt_marker, exact.T_em_sensor, HandEyeOptions{.robust = false});
  ASSERT_FALSE(e);
  EXPECT_EQ(e.error().code, ErrorCode::Degenerate);
  EXPECT_NE(e.error().message.find("do not determine X and Y"), std::string::npos) << e.error().message;

  const PoseSet set = tool_poses(rng, 30, 60.0, 0.2, 0.1, /*z_axis_only=*/true);
  auto r = solve_hand_eye(set.T_opt_marker, set.T_em_sensor, HandEyeOptions{.robust = false});
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_FALSE(r->usable());
  EXPECT_GT(r->rotation_spread_deg, 30.0);
  EXPECT_LT(r->rotation_axis_spread_deg, 1.0);
  EXPECT_NE(r->degeneracy().find("one axis"), std::string::npos) << r->degeneracy();
}

TEST(HandEye, ReportLimitsAreTheCallers) {
  std::mt19937_64 rng(50);
  const PoseSet set = tool_poses(rng, 30, 40.0, 0.2, 0.1);
  HandEyeOptions strict;
  strict.robust = false;
  strict.max_position_rms_mm = 0.05;
  auto r = solve_hand_eye(set.T_opt_marker, set.T_em_sensor, strict);
  ASSERT_TRUE(r);
  EXPECT_FALSE(r->usable());
  EXPECT_NE(r->degeneracy().find("position residual RMS"), std::string::npos) << r->degeneracy();
  strict.max_position_rms_mm = 5.0;
  auto ok = solve_hand_eye(set.T_opt_marker, set.T_em_sensor, strict);
  ASSERT_TRUE(ok);
  EXPECT_TRUE(ok->usable()) << ok->degeneracy();
}

}  // namespace
}  // namespace hybridtrack::registration
