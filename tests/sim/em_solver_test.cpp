#include "hybridtrack/sim/em_solver.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

#include "hybridtrack/sim/em_field.hpp"

namespace hybridtrack::sim {
namespace {

constexpr Hemisphere kAllHemispheres[] = {Hemisphere::Forward, Hemisphere::Aft,  Hemisphere::Upper,
                                          Hemisphere::Lower,   Hemisphere::Left, Hemisphere::Right};

Eigen::Vector3d random_unit(std::mt19937_64& rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  return Eigen::Vector3d(n(rng), n(rng), n(rng)).normalized();
}

Eigen::Quaterniond random_rotation(std::mt19937_64& rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  return Eigen::Quaterniond(n(rng), n(rng), n(rng), n(rng)).normalized();
}

/// A random pose at a range in [r_min, r_max] mm inside `hemisphere`, at least ~3 deg from its
/// boundary plane (on the plane the hemisphere does not decide the sign).
Pose random_pose(std::mt19937_64& rng, double r_min, double r_max, Hemisphere hemisphere) {
  std::uniform_real_distribution<double> range(r_min, r_max);
  Eigen::Vector3d u = random_unit(rng);
  while (std::abs(u.dot(hemisphere_axis(hemisphere))) < 0.05) u = random_unit(rng);
  if (u.dot(hemisphere_axis(hemisphere)) < 0.0) u = -u;
  return *Pose::from_quaternion(random_rotation(rng), range(rng) * u);
}

Pose pose_at(const Eigen::Vector3d& p, const Eigen::Quaterniond& q = Eigen::Quaterniond::Identity()) {
  return *Pose::from_quaternion(q, p);
}

TEST(EmSolver, IdealCouplingMatchesTheFieldModelRoundTrip) {
  std::mt19937_64 rng(1);
  for (int i = 0; i < 20; ++i) {
    const Pose T = random_pose(rng, 150.0, 600.0, Hemisphere::Forward);
    const Eigen::Matrix3d S_field = coupling(EmEmitter{}, T);
    EXPECT_LT((ideal_coupling(T, kDefaultCoilMoment) - S_field).norm(), 1e-12 * S_field.norm());
  }
}

TEST(EmSolver, ClosedFormIsExactWithoutNoise) {
  std::mt19937_64 rng(2);
  for (int i = 0; i < 50; ++i) {
    const Pose T = random_pose(rng, 150.0, 600.0, Hemisphere::Forward);
    Result<Pose> r = closed_form_pose(coupling(EmEmitter{}, T), kDefaultCoilMoment, Hemisphere::Forward);
    ASSERT_TRUE(r) << r.error().message;
    EXPECT_LT(translation_distance_mm(*r, T), 1e-8);
    EXPECT_LT(rotation_distance_rad(*r, T), 1e-8);
  }
}

TEST(EmSolver, RecoversExactPoseInEveryHemisphere) {
  std::mt19937_64 rng(3);
  int max_iterations = 0;
  for (const Hemisphere hemisphere : kAllHemispheres) {
    EmSolverOptions options;
    options.hemisphere = hemisphere;
    for (int i = 0; i < 100; ++i) {
      const Pose T = random_pose(rng, 150.0, 600.0, hemisphere);
      Result<EmSolveReport> r = solve_pose(coupling(EmEmitter{}, T), options);
      ASSERT_TRUE(r) << r.error().message;
      ASSERT_TRUE(r->usable()) << to_string(hemisphere) << " " << to_string(r->termination);
      EXPECT_LT(translation_distance_mm(r->T_emitter_sensor, T), 1e-6) << to_string(hemisphere);
      EXPECT_LT(rotation_distance_rad(r->T_emitter_sensor, T), 1e-6) << to_string(hemisphere);
      EXPECT_LT(r->field_residual, 1e-12);
      max_iterations = std::max(max_iterations, r->iterations);
    }
  }
  EXPECT_LE(max_iterations, 5);
}

TEST(EmSolver, HemisphereChoosesTheSignOfThePosition) {
  const Pose T = pose_at(Eigen::Vector3d(250.0, -120.0, 80.0),
                         Eigen::Quaterniond(Eigen::AngleAxisd(0.8, Eigen::Vector3d(1, 2, 3).normalized())));
  const Eigen::Matrix3d S = coupling(EmEmitter{}, T);
  // The matrix of the mirrored position is the same: the sign is not observable.
  EXPECT_LT((coupling(EmEmitter{}, pose_at(-T.translation(), T.rotation())) - S).norm(), 1e-12 * S.norm());
  for (const Hemisphere hemisphere : kAllHemispheres) {
    EmSolverOptions options;
    options.hemisphere = hemisphere;
    Result<EmSolveReport> r = solve_pose(S, options);
    ASSERT_TRUE(r);
    const Eigen::Vector3d p = r->T_emitter_sensor.translation();
    EXPECT_GT(p.dot(hemisphere_axis(hemisphere)), 0.0) << to_string(hemisphere);
    const bool same_side = T.translation().dot(hemisphere_axis(hemisphere)) > 0.0;
    const Eigen::Vector3d expected = same_side ? T.translation() : Eigen::Vector3d(-T.translation());
    EXPECT_LT((p - expected).norm(), 1e-6) << to_string(hemisphere);
    EXPECT_LT(rotation_distance_rad(r->T_emitter_sensor, T), 1e-6);  // orientation is the same either way
  }
  // Flock of Birds axes: z points down, so Upper is -z.
  EXPECT_EQ(hemisphere_axis(Hemisphere::Upper), Eigen::Vector3d(0, 0, -1));
  EXPECT_EQ(hemisphere_axis(Hemisphere::Right), Eigen::Vector3d(0, 1, 0));
}

/// Monte-Carlo 3-D position RMS (mm) and rotation-angle RMS (rad) at `range_mm`.
EmJitter monte_carlo_jitter(double range_mm, double sigma, int n, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  double sum_p = 0.0;
  double sum_a = 0.0;
  for (int i = 0; i < n; ++i) {
    const Pose T = random_pose(rng, range_mm, range_mm, Hemisphere::Forward);
    Eigen::Matrix3d S = coupling(EmEmitter{}, T);
    add_field_noise(S, sigma, rng);
    EmSolverOptions options;
    options.hemisphere = Hemisphere::Forward;
    Result<EmSolveReport> r = solve_pose(S, options);
    EXPECT_TRUE(r && r->converged);
    if (!r) continue;
    const Pose& solved = r->T_emitter_sensor;
    sum_p += std::pow(translation_distance_mm(solved, T), 2);
    sum_a += std::pow(rotation_distance_rad(solved, T), 2);
  }
  return EmJitter{std::sqrt(sum_p / n), std::sqrt(sum_a / n)};
}

TEST(EmNoise, JitterAt305mmMatchesFlockOfBirdsResolution) {
  const double sigma = field_noise_sigma(kDefaultCoilMoment);
  ASSERT_GT(sigma, 0.0);
  const EmJitter predicted = predicted_jitter(kDefaultCoilMoment, sigma, 305.0);
  EXPECT_NEAR(predicted.position_rms_mm, 0.5, 1e-9);
  const EmJitter measured = monte_carlo_jitter(305.0, sigma, 1500, 11);
  EXPECT_NEAR(measured.position_rms_mm, 0.5, 0.1);
  EXPECT_NEAR(measured.angle_rms_rad, predicted.angle_rms_rad, 0.1 * predicted.angle_rms_rad);
  // Flock of Birds: 0.2 deg nominal; the dipole physics ties it to the position figure.
  EXPECT_GT(rad_to_deg(measured.angle_rms_rad), 0.1);
  EXPECT_LT(rad_to_deg(measured.angle_rms_rad), 0.4);
  std::printf("[ info ] sigma %.4g fu; jitter at 305 mm: %.3f mm, %.3f deg (predicted %.3f mm, %.3f deg)\n", sigma,
              measured.position_rms_mm, rad_to_deg(measured.angle_rms_rad), predicted.position_rms_mm,
              rad_to_deg(predicted.angle_rms_rad));
}

TEST(EmNoise, JitterGrowsAsRangeToTheFourthAndAngleAsRangeCubed) {
  const double sigma = field_noise_sigma(kDefaultCoilMoment);
  const EmJitter near = monte_carlo_jitter(250.0, sigma, 1000, 12);
  const EmJitter far = monte_carlo_jitter(500.0, sigma, 1000, 13);
  const double position_ratio = far.position_rms_mm / near.position_rms_mm;
  const double angle_ratio = far.angle_rms_rad / near.angle_rms_rad;
  EXPECT_NEAR(position_ratio, 16.0, 4.0);
  EXPECT_NEAR(angle_ratio, 8.0, 2.0);
  // The linearised prediction follows the power laws exactly.
  EXPECT_NEAR(predicted_jitter(kDefaultCoilMoment, sigma, 500.0).position_rms_mm /
                  predicted_jitter(kDefaultCoilMoment, sigma, 250.0).position_rms_mm,
              16.0, 1e-9);
  EXPECT_NEAR(predicted_jitter(kDefaultCoilMoment, sigma, 500.0).angle_rms_rad /
                  predicted_jitter(kDefaultCoilMoment, sigma, 250.0).angle_rms_rad,
              8.0, 1e-9);
  std::printf("[ info ] jitter ratio 500/250 mm: position %.2f, angle %.2f\n", position_ratio, angle_ratio);
}

/// RMS position error (mm) of the ideal solver reading an emitter with coil errors of scale
/// `scale` (gains (1, -1, 0.5) scale, tilts (1, -0.5, 1) scale rad) over random poses.
double intrinsic_rms_mm(double scale, int n) {
  EmEmitter emitter;
  emitter.coil_matrix =
      coil_matrix_with_errors(scale * Eigen::Vector3d(1.0, -1.0, 0.5), scale * Eigen::Vector3d(1.0, -0.5, 1.0));
  std::mt19937_64 rng(6);
  double sum_sq = 0.0;
  for (int i = 0; i < n; ++i) {
    const Pose T = random_pose(rng, 150.0, 600.0, Hemisphere::Forward);
    Result<EmSolveReport> r = solve_pose(coupling(emitter, T), EmSolverOptions{});
    EXPECT_TRUE(r && r->usable());
    if (r) sum_sq += std::pow(translation_distance_mm(r->T_emitter_sensor, T), 2);
  }
  return std::sqrt(sum_sq / n);
}

TEST(EmSolver, IntrinsicErrorGrowsLinearlyWithTheCoilErrors) {
  const double small = intrinsic_rms_mm(1e-3, 200);
  const double large = intrinsic_rms_mm(2e-3, 200);
  EXPECT_NEAR(large / small, 2.0, 0.1);
  EXPECT_LT(intrinsic_rms_mm(0.0, 20), 1e-6);
}

TEST(EmSolver, NonIdealCoilsGiveASmoothSmallIntrinsicError) {
  EmEmitter emitter;
  emitter.coil_matrix =
      coil_matrix_with_errors(Eigen::Vector3d(1e-3, -1e-3, 0.5e-3), Eigen::Vector3d(1e-3, -0.5e-3, 1e-3));
  std::mt19937_64 rng(4);
  double sum_sq = 0.0;
  double max_jump = 0.0;
  const int n = 300;
  for (int i = 0; i < n; ++i) {
    const Pose T = random_pose(rng, 150.0, 600.0, Hemisphere::Forward);
    Result<EmSolveReport> r = solve_pose(coupling(emitter, T), EmSolverOptions{});
    ASSERT_TRUE(r && r->usable());
    const Eigen::Vector3d error = r->T_emitter_sensor.translation() - T.translation();
    sum_sq += error.squaredNorm();
    // Smooth: moving the sensor by 1 mm changes the error by a small fraction of a millimetre.
    const Pose T_moved = pose_at(T.translation() + Eigen::Vector3d(0.6, -0.5, 0.6), T.rotation());
    Result<EmSolveReport> r_moved = solve_pose(coupling(emitter, T_moved), EmSolverOptions{});
    ASSERT_TRUE(r_moved && r_moved->usable());
    const Eigen::Vector3d error_moved = r_moved->T_emitter_sensor.translation() - T_moved.translation();
    max_jump = std::max(max_jump, (error_moved - error).norm());
  }
  const double rms = std::sqrt(sum_sq / n);
  EXPECT_GT(rms, 0.05);  // nonzero
  EXPECT_LT(rms, 3.0);   // small
  EXPECT_LT(max_jump, 0.02);
  std::printf("[ info ] coil errors 1e-3: intrinsic position error RMS %.3f mm, max change per 1 mm %.4f mm\n", rms,
              max_jump);
}

TEST(EmSolver, DistorterNearTheSensorShiftsThePositionByMillimetres) {
  const Pose T =
      pose_at(Eigen::Vector3d(305.0, 0.0, 0.0), Eigen::Quaterniond(Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitY())));
  EmEnvironment near;
  near.rods.push_back({Eigen::Vector3d(305.0, 0.0, 70.0), Eigen::Vector3d(1, 0, 0), 150.0, 10.0, 200.0, 8});
  EmEnvironment far = near;
  far.rods[0].center_mm = Eigen::Vector3d(305.0, 0.0, 1500.0);
  Result<EmSolveReport> clean = solve_pose(coupling(EmEmitter{}, T), EmSolverOptions{});
  Result<EmSolveReport> distorted = solve_pose(coupling(EmEmitter{}, near, T), EmSolverOptions{});
  Result<EmSolveReport> barely = solve_pose(coupling(EmEmitter{}, far, T), EmSolverOptions{});
  ASSERT_TRUE(clean && distorted && barely);
  EXPECT_TRUE(distorted->converged);
  const double shift = translation_distance_mm(distorted->T_emitter_sensor, T);
  EXPECT_GT(shift, 1.0);
  EXPECT_LT(shift, 50.0);
  EXPECT_GT(distorted->field_residual, 100.0 * clean->field_residual);
  EXPECT_LT(translation_distance_mm(barely->T_emitter_sensor, T), 0.05);
  std::printf("[ info ] steel rod 70 mm from the sensor: %.2f mm, %.2f deg, residual %.3g\n", shift,
              rotation_distance_deg(distorted->T_emitter_sensor, T), distorted->field_residual);
}

TEST(EmSolver, IterationCapIsReportedNotHidden) {
  std::mt19937_64 rng(5);
  const Pose T = random_pose(rng, 300.0, 300.0, Hemisphere::Forward);
  Eigen::Matrix3d S = coupling(EmEmitter{}, T);
  add_field_noise(S, 10.0 * field_noise_sigma(kDefaultCoilMoment), rng);
  EmSolverOptions options;
  options.max_iterations = 1;
  Result<EmSolveReport> r = solve_pose(S, options);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->iterations, 1);
  EXPECT_FALSE(r->converged);
  EXPECT_EQ(r->termination, EmTermination::MaxIterations);
  EXPECT_FALSE(r->usable());
  options.max_iterations = 50;
  r = solve_pose(S, options);
  ASSERT_TRUE(r);
  EXPECT_TRUE(r->usable());
  EXPECT_GT(r->iterations, 1);
  EXPECT_GT(r->field_residual, 0.0);
}

TEST(EmSolver, BadInputIsAnError) {
  Eigen::Matrix3d S = Eigen::Matrix3d::Identity();
  S(1, 2) = std::nan("");
  Result<EmSolveReport> r = solve_pose(S, EmSolverOptions{});
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, ErrorCode::InvalidArgument);
  EXPECT_NE(r.error().message.find("NaN"), std::string::npos);
  r = solve_pose(Eigen::Matrix3d::Zero(), EmSolverOptions{});
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, ErrorCode::Degenerate);
  EmSolverOptions bad;
  bad.max_iterations = 0;
  r = solve_pose(Eigen::Matrix3d::Identity(), bad);
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("max_iterations 0"), std::string::npos);
  bad = EmSolverOptions{};
  bad.coil_moment = -1.0;
  r = solve_pose(Eigen::Matrix3d::Identity(), bad);
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("coil moment -1"), std::string::npos);
}

}  // namespace
}  // namespace hybridtrack::sim
