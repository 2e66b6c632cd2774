#include "hybridtrack/sim/em_field.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>
#include <utility>

namespace hybridtrack::sim {
namespace {

constexpr double kM = kDefaultCoilMoment;

Pose at(const Eigen::Vector3d& p_mm, const Eigen::Vector3d& rotvec_rad = Eigen::Vector3d::Zero()) {
  return *Pose::from_rotation_vector(rotvec_rad, p_mm);
}

TEST(DipoleField, OnAxisIsTwoKmOverRCubed) {
  const Eigen::Vector3d m(0.0, 0.0, kM);
  for (const double r : {150.0, 305.0, 600.0}) {
    const Eigen::Vector3d h = dipole_field(m, Eigen::Vector3d(0.0, 0.0, r));
    const double expected = 2.0 * kDipoleConstant * kM / (r * r * r);
    EXPECT_NEAR(h.z(), expected, 1e-12 * expected) << "r = " << r;
    EXPECT_NEAR(h.x(), 0.0, 1e-12 * expected);
    EXPECT_NEAR(h.y(), 0.0, 1e-12 * expected);
    // Also on the negative axis: the field is even in r.
    const Eigen::Vector3d h_back = dipole_field(m, Eigen::Vector3d(0.0, 0.0, -r));
    EXPECT_NEAR((h_back - h).norm(), 0.0, 1e-12 * expected);
  }
  // 1e9 fu mm^3 / 305^3 * 2 = 70.5 fu: the documented scale of the default emitter.
  EXPECT_NEAR(dipole_field(m, Eigen::Vector3d(0, 0, 305.0)).z(), 2e9 / (305.0 * 305.0 * 305.0), 1e-9);
}

TEST(DipoleField, EquatorialIsMinusKmOverRCubed) {
  const Eigen::Vector3d m(kM, 0.0, 0.0);
  for (const Eigen::Vector3d& dir : {Eigen::Vector3d(0, 1, 0), Eigen::Vector3d(0, 0.6, -0.8)}) {
    const double r = 250.0;
    const Eigen::Vector3d h = dipole_field(m, r * dir);
    const double expected = -kDipoleConstant * kM / (r * r * r);
    EXPECT_NEAR(h.x(), expected, 1e-12 * std::abs(expected));
    EXPECT_NEAR(h.tail<2>().norm(), 0.0, 1e-12 * std::abs(expected));
  }
}

TEST(DipoleField, OffAxisMatchesSphericalComponentsAndFallsAsRCubed) {
  // H_r = 2 k m cos(theta) / r^3, H_theta = k m sin(theta) / r^3 (theta from the moment axis).
  const Eigen::Vector3d m(0.0, 0.0, kM);
  const double theta = 0.7;
  const double r = 400.0;
  const Eigen::Vector3d r_hat(std::sin(theta), 0.0, std::cos(theta));
  const Eigen::Vector3d theta_hat(std::cos(theta), 0.0, -std::sin(theta));
  const Eigen::Vector3d h = dipole_field(m, r * r_hat);
  const double km_r3 = kDipoleConstant * kM / (r * r * r);
  EXPECT_NEAR(h.dot(r_hat), 2.0 * km_r3 * std::cos(theta), 1e-12 * km_r3);
  EXPECT_NEAR(h.dot(theta_hat), km_r3 * std::sin(theta), 1e-12 * km_r3);
  EXPECT_NEAR(h.y(), 0.0, 1e-12 * km_r3);
  const Eigen::Vector3d h_double = dipole_field(m, 2.0 * r * r_hat);
  EXPECT_NEAR(h_double.norm() / h.norm(), 1.0 / 8.0, 1e-12);
}

TEST(EmEmitter, CouplingColumnsAreCoilFieldsInTheSensorFrame) {
  // Sensor on the +x axis at 300 mm, turned 90 deg about z: R^T x = -y, R^T y = x.
  const double r = 300.0;
  const double km_r3 = kDipoleConstant * kM / (r * r * r);
  const Eigen::Matrix3d S = coupling(EmEmitter{}, at(Eigen::Vector3d(r, 0, 0), Eigen::Vector3d(0, 0, kPi / 2)));
  Eigen::Matrix3d expected;
  // coil x: 2 km/r^3 along emitter x (axial) -> sensor -y; coil y: -km/r^3 along emitter y -> sensor x;
  // coil z: -km/r^3 along emitter z -> sensor z.
  expected << 0.0, -km_r3, 0.0,  //
      -2.0 * km_r3, 0.0, 0.0,    //
      0.0, 0.0, -km_r3;
  EXPECT_LT((S - expected).norm(), 1e-12 * km_r3) << S;
}

TEST(EmEmitter, CoilMatrixWithErrorsHasTheStatedGainsAndAngles) {
  EXPECT_LT(
      (coil_matrix_with_errors(Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero()) - Eigen::Matrix3d::Identity()).norm(),
      1e-15);
  const Eigen::Vector3d gains(1e-3, -2e-3, 0.5e-3);
  const Eigen::Vector3d tilts(1e-3, 2e-3, -3e-3);
  const Eigen::Matrix3d C = coil_matrix_with_errors(gains, tilts);
  for (int j = 0; j < 3; ++j) EXPECT_NEAR(C.col(j).norm(), 1.0 + gains(j), 1e-15);
  const auto angle = [&](int a, int b) { return std::acos(C.col(a).normalized().dot(C.col(b).normalized())); };
  // Exact to first order; the second-order terms are ~ t^3 / 2 ~ 1e-9 rad here.
  EXPECT_NEAR(angle(0, 1), kPi / 2 - tilts(0), 1e-8);
  EXPECT_NEAR(angle(1, 2), kPi / 2 - tilts(1), 1e-8);
  EXPECT_NEAR(angle(2, 0), kPi / 2 - tilts(2), 1e-8);
  EmEmitter emitter;
  emitter.coil_matrix = C;
  EXPECT_LT((emitter.moment(1) - kM * C.col(1)).norm(), 1e-6);
}

TEST(InducedSphere, MomentMatchesTheTextbookFormula) {
  const InducedSphere sphere{Eigen::Vector3d(10, 20, 30), 5.0, 3.0};
  const Eigen::Vector3d h(0.5, -1.0, 2.0);
  // 4 pi a^3 (mu_r - 1)/(mu_r + 2) = 4 pi * 125 * 0.4 = 200 pi.
  EXPECT_LT((sphere_moment(sphere, h) - 200.0 * kPi * h).norm(), 1e-10);
  // A very permeable sphere tends to 4 pi a^3 H; mu_r = 1 induces nothing.
  EXPECT_NEAR(sphere_moment({Eigen::Vector3d::Zero(), 1.0, 1e9}, Eigen::Vector3d::UnitX()).x(), 4.0 * kPi, 1e-7);
  EXPECT_EQ(sphere_moment({Eigen::Vector3d::Zero(), 1.0, 1.0}, h).norm(), 0.0);
}

TEST(InducedSphere, ExteriorFieldAtPoleAndEquatorMatchesTheBoundaryConditions) {
  // Small sphere far from the emitter sits in a nearly uniform field H0. Exact solution: at the
  // pole (along H0) H = 3 mu_r/(mu_r + 2) H0 (normal B continuous), at the equator
  // H = 3/(mu_r + 2) H0 (tangential H continuous).
  const double mu_r = 50.0;
  const double a = 1.0;
  EmEmitter emitter;
  EmEnvironment env;
  const Eigen::Vector3d center(2000.0, 0.0, 0.0);  // on the x coil's axis: H0 along x
  env.spheres.push_back({center, a, mu_r});
  const Eigen::Vector3d h0 = coil_field(emitter, 0, center);
  ASSERT_GT(h0.x(), 0.0);
  const Eigen::Vector3d pole = center + Eigen::Vector3d(a, 0, 0);
  const Eigen::Vector3d equator = center + Eigen::Vector3d(0, a, 0);
  const Eigen::Vector3d h_pole = coil_field(emitter, 0, pole) + secondary_coil_field(emitter, env, 0, pole);
  const Eigen::Vector3d h_eq = coil_field(emitter, 0, equator) + secondary_coil_field(emitter, env, 0, equator);
  // Non-uniformity of H0 over the sphere is ~3 a / 2000 = 0.15 %.
  EXPECT_NEAR(h_pole.x() / h0.x(), 3.0 * mu_r / (mu_r + 2.0), 0.005);
  EXPECT_NEAR(h_eq.x() / h0.x(), 3.0 / (mu_r + 2.0), 0.005);
  // And without the sphere the pole field would be ~1, so the test can tell.
  EXPECT_GT(h_pole.x() / h0.x(), 2.5);
}

TEST(InducedRod, DemagnetizingFactorKnownValues) {
  EXPECT_NEAR(axial_demagnetizing_factor(1.0), 1.0 / 3.0, 1e-15);
  EXPECT_NEAR(axial_demagnetizing_factor(1.0 + 1e-4), 1.0 / 3.0, 1e-4);
  EXPECT_NEAR(axial_demagnetizing_factor(1.0 - 1e-4), 1.0 / 3.0, 1e-4);
  // Osborn (1945) tables: prolate c = 2, 5, 10; oblate c = 0.5.
  EXPECT_NEAR(axial_demagnetizing_factor(2.0), 0.1736, 2e-4);
  EXPECT_NEAR(axial_demagnetizing_factor(5.0), 0.0558, 2e-4);
  EXPECT_NEAR(axial_demagnetizing_factor(10.0), 0.0203, 1e-4);
  EXPECT_NEAR(axial_demagnetizing_factor(0.5), 0.5272, 2e-4);
  // Slender limit (ln(2c) - 1)/c^2.
  const double c = 200.0;
  EXPECT_NEAR(axial_demagnetizing_factor(c), (std::log(2.0 * c) - 1.0) / (c * c), 1e-3 / (c * c));
}

TEST(InducedRod, AlignedWithTheFieldIsMagnetisedMoreThanAcrossIt) {
  InducedRod rod;  // 150 mm x 10 mm steel, mu_r = 100, 8 segments, axis x
  const double n_a = axial_demagnetizing_factor(15.0);
  const double n_t = 0.5 * (1.0 - n_a);
  const double chi = rod.mu_r - 1.0;
  const Eigen::Vector3d along = rod_segment_moment(rod, Eigen::Vector3d(1, 0, 0));
  const Eigen::Vector3d across = rod_segment_moment(rod, Eigen::Vector3d(0, 1, 0));
  EXPECT_GT(along.norm(), 10.0 * across.norm());
  EXPECT_NEAR(along.norm() / across.norm(), (chi / (1 + n_a * chi)) / (chi / (1 + n_t * chi)), 1e-9);
  EXPECT_NEAR(along.normalized().x(), 1.0, 1e-15);
  EXPECT_NEAR(across.normalized().y(), 1.0, 1e-15);
  // A field at 45 deg gives a moment leaning towards the axis.
  const Eigen::Vector3d oblique = rod_segment_moment(rod, Eigen::Vector3d(1, 1, 0).normalized());
  EXPECT_GT(oblique.x(), 5.0 * oblique.y());
}

TEST(InducedRod, StubbyOneSegmentRodActsLikeASphereOfItsVolume) {
  // L = d gives N = 1/3 in every direction, as for a sphere: moment = V chi 3/(chi + 3) H.
  const InducedRod rod{Eigen::Vector3d::Zero(), Eigen::Vector3d(0, 0, 1), 10.0, 10.0, 40.0, 1};
  const InducedSphere sphere{Eigen::Vector3d::Zero(), 5.0, 40.0};
  const Eigen::Vector3d h(0.3, -0.2, 0.9);
  const double volume_ratio = (kPi * 25.0 * 10.0) / (4.0 / 3.0 * kPi * 125.0);
  EXPECT_LT((rod_segment_moment(rod, h) - volume_ratio * sphere_moment(sphere, h)).norm(), 1e-9);
}

TEST(InducedRod, SegmentCentresSpanTheRodSymmetrically) {
  const InducedRod rod{Eigen::Vector3d(100, 0, 0), Eigen::Vector3d(0, 1, 0), 80.0, 5.0, 100.0, 4};
  EXPECT_LT((rod_segment_center(rod, 0) - Eigen::Vector3d(100, -30, 0)).norm(), 1e-12);
  EXPECT_LT((rod_segment_center(rod, 3) - Eigen::Vector3d(100, 30, 0)).norm(), 1e-12);
}

TEST(Distorters, FarDistorterHasNegligibleEffect) {
  EmEmitter emitter;
  EmEnvironment env;
  env.spheres.push_back({Eigen::Vector3d(3000, 2000, 0), 30.0, 1000.0});
  env.rods.push_back({Eigen::Vector3d(-2500, 0, 1500), Eigen::Vector3d(0, 0, 1), 150.0, 10.0, 1000.0, 8});
  const Pose T_emitter_sensor = at(Eigen::Vector3d(300, 50, -40), Eigen::Vector3d(0.2, -0.4, 0.1));
  const Eigen::Matrix3d clean = coupling(emitter, T_emitter_sensor);
  const Eigen::Matrix3d distorted = coupling(emitter, env, T_emitter_sensor);
  const double relative = (distorted - clean).norm() / clean.norm();
  EXPECT_LT(relative, 1e-5);
  EXPECT_GT(relative, 0.0);  // present, only tiny
}

TEST(Distorters, RodNearTheSensorChangesTheCouplingByPercent) {
  EmEmitter emitter;
  EmEnvironment env;
  env.rods.push_back({Eigen::Vector3d(305, 60, 0), Eigen::Vector3d(1, 0, 0), 150.0, 10.0, 200.0, 8});
  const Pose T_emitter_sensor = at(Eigen::Vector3d(305, 0, 0));
  const Eigen::Matrix3d clean = coupling(emitter, T_emitter_sensor);
  const double relative = (coupling(emitter, env, T_emitter_sensor) - clean).norm() / clean.norm();
  EXPECT_GT(relative, 0.01);
  EXPECT_LT(relative, 1.0);
}

TEST(Distorters, EarthFieldCancelsAfterBackgroundSubtraction) {
  EmEmitter emitter;
  EmEnvironment env;
  env.earth_field = Eigen::Vector3d(2.0, -1.0, 3.0);  // exaggerated, fu
  env.spheres.push_back({Eigen::Vector3d(250, -80, 60), 15.0, 500.0});
  env.rods.push_back({Eigen::Vector3d(350, 80, 0), Eigen::Vector3d(0, 0.6, 0.8), 150.0, 10.0, 200.0, 6});
  ASSERT_TRUE(validate(env));
  const Pose T_emitter_sensor = at(Eigen::Vector3d(320, 10, 20), Eigen::Vector3d(-0.3, 0.5, 1.2));
  const EmRawCycle raw = measure_raw_cycle(emitter, env, T_emitter_sensor);
  const Eigen::Matrix3d S = coupling(emitter, env, T_emitter_sensor);
  // The raw readings are visibly offset by the background ...
  EXPECT_GT(raw.all_off.norm(), 3.0);
  EXPECT_GT((raw.coil_on - S).norm(), 3.0);
  // ... which includes the Earth field's induced part (not just the Earth field itself) ...
  const Eigen::Matrix3d R = T_emitter_sensor.rotation_matrix();
  EXPECT_GT((raw.all_off - R.transpose() * env.earth_field).norm(), 1e-4);
  // ... and cancels exactly after subtraction.
  EXPECT_LT((subtract_background(raw) - S).norm(), 1e-12 * S.norm());
}

TEST(Distorters, ValidateNamesTheBadValue) {
  EmEnvironment env;
  env.rods.push_back({Eigen::Vector3d::Zero(), Eigen::Vector3d(1, 1, 0), 150.0, 10.0, 100.0, 8});
  Result<void> r = validate(env);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, ErrorCode::InvalidArgument);
  EXPECT_NE(r.error().message.find("rod 0: axis norm"), std::string::npos) << r.error().message;
  env.rods[0].axis = Eigen::Vector3d(1, 0, 0);
  env.spheres.push_back({Eigen::Vector3d::Zero(), -2.0, 100.0});
  r = validate(env);
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("sphere 0: radius -2"), std::string::npos) << r.error().message;
  env.spheres[0].radius_mm = 2.0;
  EXPECT_TRUE(validate(env));
}

TEST(FieldNoise, EntriesGetIndependentGaussianNoiseOfTheGivenSigma) {
  std::mt19937_64 rng(7);
  const double sigma = 0.3;
  double sum = 0.0;
  double sum_sq = 0.0;
  const int n = 4000;
  for (int i = 0; i < n; ++i) {
    Eigen::Matrix3d S = Eigen::Matrix3d::Constant(5.0);
    add_field_noise(S, sigma, rng);
    const Eigen::Matrix3d d = S - Eigen::Matrix3d::Constant(5.0);
    sum += d.sum();
    sum_sq += d.squaredNorm();
  }
  const double count = 9.0 * n;
  EXPECT_NEAR(sum / count, 0.0, 4.0 * sigma / std::sqrt(count));
  EXPECT_NEAR(std::sqrt(sum_sq / count), sigma, 0.02 * sigma);
  Eigen::Matrix3d untouched = Eigen::Matrix3d::Identity();
  add_field_noise(untouched, 0.0, rng);
  EXPECT_EQ(untouched, Eigen::Matrix3d::Identity());
}

TEST(FieldNoise, GaussianIsTheDefaultAndDrawsExactlyTheNormalSequence) {
  // Known answer: tail_dof 0 adds the nine normal draws of the generator in storage order.
  std::mt19937_64 rng(21), same(21);
  Eigen::Matrix3d S = Eigen::Matrix3d::Zero();
  add_field_noise(S, 0.4, rng, 0.0);
  std::normal_distribution<double> normal(0.0, 0.4);
  for (int i = 0; i < 9; ++i) EXPECT_EQ(S.data()[i], normal(same)) << i;
  EXPECT_EQ(rng(), same());  // nothing more was drawn
}

/// Share of noise entries beyond 3 sigma and the entries' RMS, over `matrices` draws.
std::pair<double, double> tail_share_and_rms(double sigma, double tail_dof, int matrices, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  double sum_sq = 0.0;
  int beyond = 0;
  for (int i = 0; i < matrices; ++i) {
    Eigen::Matrix3d S = Eigen::Matrix3d::Zero();
    add_field_noise(S, sigma, rng, tail_dof);
    sum_sq += S.squaredNorm();
    for (int k = 0; k < 9; ++k) beyond += std::abs(S.data()[k]) > 3.0 * sigma ? 1 : 0;
  }
  const double count = 9.0 * matrices;
  return {beyond / count, std::sqrt(sum_sq / count)};
}

TEST(FieldNoise, StudentTailsKeepTheSigmaAndPutMoreEntriesFarOut) {
  const double sigma = 0.3;
  const auto [gauss_share, gauss_rms] = tail_share_and_rms(sigma, 0.0, 20000, 3);
  // nu = 5: P(|t_5| > 3 sqrt(5/3)) = 1.17 %, finite fourth moment (the RMS converges).
  const auto [t5_share, t5_rms] = tail_share_and_rms(sigma, 5.0, 20000, 3);
  // nu = 3: P(|t_3| > 3 sqrt(3)) = 1.38 %; its sample RMS converges slowly (infinite kurtosis).
  const auto [t3_share, t3_rms] = tail_share_and_rms(sigma, 3.0, 20000, 3);
  EXPECT_NEAR(gauss_share, 0.0027, 0.0008);
  EXPECT_NEAR(t5_share, 0.0117, 0.0015);
  EXPECT_NEAR(t3_share, 0.0138, 0.0015);
  EXPECT_NEAR(gauss_rms, sigma, 0.02 * sigma);
  EXPECT_NEAR(t5_rms, sigma, 0.04 * sigma);
  EXPECT_NEAR(t3_rms, sigma, 0.15 * sigma);
  // Many degrees of freedom approach the Gaussian (P(|t_200| > 3 sqrt(200/198)) = 0.29 %).
  const auto [t200_share, t200_rms] = tail_share_and_rms(sigma, 200.0, 20000, 3);
  EXPECT_NEAR(t200_share, 0.0029, 0.0008);
  EXPECT_NEAR(t200_rms, sigma, 0.02 * sigma);
}

TEST(FieldNoise, TailDegreesOfFreedomAreZeroOrAboveTwo) {
  EXPECT_TRUE(valid_noise_tail_dof(0.0));
  EXPECT_TRUE(valid_noise_tail_dof(2.5));
  EXPECT_TRUE(valid_noise_tail_dof(30.0));
  EXPECT_FALSE(valid_noise_tail_dof(2.0));  // infinite variance: no sigma to scale to
  EXPECT_FALSE(valid_noise_tail_dof(1.0));
  EXPECT_FALSE(valid_noise_tail_dof(-3.0));
  EXPECT_FALSE(valid_noise_tail_dof(std::numeric_limits<double>::infinity()));
  EXPECT_FALSE(valid_noise_tail_dof(std::numeric_limits<double>::quiet_NaN()));
}

TEST(EmEmitter, CoilMatrixWithGainsIsTheFullFormulaBitForBit) {
  const Eigen::Vector3d tilt(0.004, -0.002, 0.003), gain(0.004, -0.004, 0.002);
  const Eigen::Matrix3d directions = coil_matrix_with_errors(Eigen::Vector3d::Zero(), tilt);
  EXPECT_EQ(coil_matrix_with_gains(directions, gain), coil_matrix_with_errors(gain, tilt));
  EXPECT_EQ(coil_matrix_with_gains(directions, Eigen::Vector3d::Zero()), directions);
  for (int j = 0; j < 3; ++j) EXPECT_NEAR(directions.col(j).norm(), 1.0, 1e-15);
}

}  // namespace
}  // namespace hybridtrack::sim
