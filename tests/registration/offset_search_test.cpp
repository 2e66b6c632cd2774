#include "hybridtrack/registration/offset_search.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

namespace hybridtrack::registration {
namespace {

const Eigen::Vector3d kOffset(12.0, -7.5, 41.0);  // sensor in the marker (reference LED) frame, mm

Pose registration() {
  return *Pose::from_rotation_vector(Eigen::Vector3d(0.3, -1.4, 0.9), Eigen::Vector3d(120, -300, -1400));
}

struct OffsetData {
  std::vector<Pose> T_opt_marker;
  std::vector<Eigen::Vector3d> p_em;
};

/// Marker poses with random orientations; EM sensor positions consistent with kOffset, with isotropic
/// noise of sigma_mm per axis on the EM positions.
OffsetData offset_data(std::mt19937_64& rng, std::size_t n, double sigma_mm) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::normal_distribution<double> noise(0.0, sigma_mm > 0.0 ? sigma_mm : 1.0);
  OffsetData d;
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Quaterniond q = Eigen::Quaterniond(u(rng), u(rng), u(rng), u(rng)).normalized();
    const Pose A = *Pose::from_quaternion(q, Eigen::Vector3d(150 * u(rng), 150 * u(rng), -1500 + 150 * u(rng)));
    Eigen::Vector3d p = registration().inverse() * (A * kOffset);
    if (sigma_mm > 0.0) p += Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
    d.T_opt_marker.push_back(A);
    d.p_em.push_back(p);
  }
  return d;
}

TEST(OffsetSearch, LeastSquaresIsExactWithoutNoise) {
  std::mt19937_64 rng(61);
  const OffsetData d = offset_data(rng, 20, 0.0);
  auto r = solve_offset_least_squares(d.T_opt_marker, d.p_em, registration());
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_TRUE(r->usable());
  EXPECT_LT((r->p_sensor_in_marker - kOffset).norm(), 1e-9);
  EXPECT_LT(r->rms_mm, 1e-9);
  EXPECT_EQ(r->evaluations, 0u);
}

TEST(OffsetSearch, MonteCarloApproachesLeastSquaresWithinItsTolerance) {
  std::mt19937_64 rng(62);
  const OffsetData d = offset_data(rng, 40, 0.5);
  auto ls = solve_offset_least_squares(d.T_opt_marker, d.p_em, registration());
  ASSERT_TRUE(ls);
  // 0.5 mm per axis over 40 poses: the least-squares offset is within a few 0.5 / sqrt(40) of the truth.
  EXPECT_LT((ls->p_sensor_in_marker - kOffset).norm(), 4.0 * 0.5 / std::sqrt(40.0));
  OffsetSearchOptions options;
  options.initial_offset_mm = Eigen::Vector3d(0, 0, 30);  // a rough guess, 17 mm off
  auto mc = search_offset_monte_carlo(d.T_opt_marker, d.p_em, registration(), options);
  ASSERT_TRUE(mc) << mc.error().message;
  EXPECT_TRUE(mc->usable()) << mc->degeneracy();
  EXPECT_EQ(mc->evaluations, options.evaluations);
  EXPECT_NEAR(mc->final_half_width_mm, 50.0 * std::pow(0.6, 24), 1e-12);
  const double distance = (mc->p_sensor_in_marker - ls->p_sensor_in_marker).norm();
  EXPECT_LE(distance, std::sqrt(3.0) * mc->final_half_width_mm);
  EXPECT_GT(distance, 0.0);           // a random search does not land on the minimiser exactly
  EXPECT_GE(mc->rms_mm, ls->rms_mm);  // least squares is the minimum
  EXPECT_NEAR(mc->rms_mm, ls->rms_mm, 1e-6);
}

TEST(OffsetSearch, ASmallerBudgetIsLessAccurate) {
  std::mt19937_64 rng(63);
  const OffsetData d = offset_data(rng, 30, 0.5);
  auto ls = solve_offset_least_squares(d.T_opt_marker, d.p_em, registration());
  ASSERT_TRUE(ls);
  OffsetSearchOptions coarse;
  coarse.evaluations = 200;
  coarse.rounds = 4;  // final half-width 50 * 0.6^3 = 10.8 mm
  auto mc = search_offset_monte_carlo(d.T_opt_marker, d.p_em, registration(), coarse);
  ASSERT_TRUE(mc);
  EXPECT_EQ(mc->evaluations, 200u);
  const double distance = (mc->p_sensor_in_marker - ls->p_sensor_in_marker).norm();
  EXPECT_LE(distance, std::sqrt(3.0) * mc->final_half_width_mm);
  EXPECT_GT(distance, 0.01);
}

TEST(OffsetSearch, MonteCarloIsDeterministicForASeed) {
  std::mt19937_64 rng(64);
  const OffsetData d = offset_data(rng, 25, 0.5);
  OffsetSearchOptions options;
  auto a = search_offset_monte_carlo(d.T_opt_marker, d.p_em, registration(), options);
  auto b = search_offset_monte_carlo(d.T_opt_marker, d.p_em, registration(), options);
  options.seed = 2;
  auto c = search_offset_monte_carlo(d.T_opt_marker, d.p_em, registration(), options);
  ASSERT_TRUE(a && b && c);
  EXPECT_EQ(a->p_sensor_in_marker, b->p_sensor_in_marker);  // bit for bit
  EXPECT_EQ(a->rms_mm, b->rms_mm);
  EXPECT_NE(a->p_sensor_in_marker, c->p_sensor_in_marker);
  EXPECT_LE((a->p_sensor_in_marker - c->p_sensor_in_marker).norm(), 2.0 * std::sqrt(3.0) * a->final_half_width_mm);
}

TEST(OffsetSearch, AMinimumOutsideTheFirstCubeIsNotUsable) {
  std::mt19937_64 rng(65);
  const OffsetData d = offset_data(rng, 25, 0.2);
  OffsetSearchOptions options;
  options.initial_offset_mm = kOffset + Eigen::Vector3d(100, 0, 0);
  options.initial_half_width_mm = 10.0;
  auto r = search_offset_monte_carlo(d.T_opt_marker, d.p_em, registration(), options);
  ASSERT_TRUE(r);
  EXPECT_TRUE(r->reached_box_edge);
  EXPECT_FALSE(r->usable());
  EXPECT_NE(r->degeneracy().find("face of its cube"), std::string::npos) << r->degeneracy();
  EXPECT_GT((r->p_sensor_in_marker - kOffset).norm(), 50.0);
}

TEST(OffsetSearch, BadArgumentsAreErrors) {
  std::mt19937_64 rng(66);
  const OffsetData d = offset_data(rng, 10, 0.0);
  const std::span<const Eigen::Vector3d> fewer = std::span<const Eigen::Vector3d>(d.p_em).first(9);
  auto mismatched = search_offset_monte_carlo(d.T_opt_marker, fewer, registration());
  ASSERT_FALSE(mismatched);
  EXPECT_EQ(mismatched.error().code, ErrorCode::InvalidArgument);
  EXPECT_NE(mismatched.error().message.find("10 marker poses, 9 EM positions"), std::string::npos);
  EXPECT_FALSE(solve_offset_least_squares(d.T_opt_marker, fewer, registration()));
  EXPECT_FALSE(solve_offset_least_squares({}, {}, registration()));
  OffsetSearchOptions bad;
  bad.shrink = 1.0;
  EXPECT_FALSE(search_offset_monte_carlo(d.T_opt_marker, d.p_em, registration(), bad));
  bad = {};
  bad.evaluations = 10;
  EXPECT_FALSE(search_offset_monte_carlo(d.T_opt_marker, d.p_em, registration(), bad));
  bad = {};
  bad.initial_half_width_mm = 0.0;
  EXPECT_FALSE(search_offset_monte_carlo(d.T_opt_marker, d.p_em, registration(), bad));
  std::vector<Eigen::Vector3d> nan_points = d.p_em;
  nan_points[3].x() = std::nan("");
  auto nan = solve_offset_least_squares(d.T_opt_marker, nan_points, registration());
  ASSERT_FALSE(nan);
  EXPECT_NE(nan.error().message.find("EM position 3"), std::string::npos);
}

}  // namespace
}  // namespace hybridtrack::registration
