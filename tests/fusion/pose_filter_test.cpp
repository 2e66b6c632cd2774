// PoseFilter: consistency against its own motion model (NEES, NIS), retrodiction of late
// measurements, the lag limit, initialisation and extrapolation.
#include "fusion_test_support.hpp"
#include "hybridtrack/fusion/pose_filter.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <random>
#include <vector>

#include "hybridtrack/detection/quantiles.hpp"

namespace hybridtrack::fusion {
namespace {

using testing::make_pose;
using testing::gaussian3;

/// The filter's own model, simulated exactly: per axis (x, dx/dt) driven by white
/// second-derivative noise of spectral density q; the increment over dt is Gaussian with
/// covariance q [dt^3/3, dt^2/2; dt^2/2, dt].
struct Truth {
  Eigen::Vector3d p = Eigen::Vector3d(0.0, 0.0, -300.0);
  Eigen::Vector3d v = Eigen::Vector3d::Zero();
  Eigen::Quaterniond q = Eigen::Quaterniond::Identity();
  Eigen::Vector3d w = Eigen::Vector3d::Zero();

  void step(double dt, double q_p, double q_r, std::mt19937_64& rng) {
    const double a = std::sqrt(dt * dt * dt / 3.0);
    const double b = (dt * dt / 2.0) / a;
    const double c = std::sqrt(dt - b * b);
    const Eigen::Vector3d z1 = gaussian3(rng, 1.0), z2 = gaussian3(rng, 1.0);
    p += dt * v + std::sqrt(q_p) * a * z1;
    v += std::sqrt(q_p) * (b * z1 + c * z2);
    const Eigen::Vector3d y1 = gaussian3(rng, 1.0), y2 = gaussian3(rng, 1.0);
    q = (quaternion_exp(dt * w + std::sqrt(q_r) * a * y1) * q).normalized();
    w += std::sqrt(q_r) * (b * y1 + c * y2);
  }
};

/// A truth whose initial state is drawn from the filter's initial uncertainty (zero velocity
/// estimate with the options' velocity sigmas), so the filter is consistent from the start.
Truth initial_truth(const PoseFilterOptions& o, std::mt19937_64& rng) {
  Truth x;
  x.p += gaussian3(rng, 20.0);
  x.v = gaussian3(rng, o.initial_velocity_sigma_mm_s);
  x.q = quaternion_exp(gaussian3(rng, 1.0));
  x.w = gaussian3(rng, o.initial_angular_velocity_sigma_rad_s);
  return x;
}

Pose measure(const Truth& x, double sigma_mm, double sigma_rad, std::mt19937_64& rng) {
  return make_pose(quaternion_exp(gaussian3(rng, sigma_rad)) * x.q, x.p + gaussian3(rng, sigma_mm));
}

double position_nees(const PoseFilter& f, const Truth& x) {
  return (f.state().p_mm - x.p).squaredNorm() / f.state().P_position(0, 0);
}

constexpr double kDt = 0.01;       // 100 Hz
constexpr double kSigmaMm = 0.25;  // per-axis measurement noise
constexpr double kSigmaRad = 0.003;

/// 99 % two-sided band of the mean of n independent chi^2_dof variables.
std::pair<double, double> mean_chi2_band(double dof, std::size_t n) {
  const double nd = static_cast<double>(n);
  return {detection::chi_square_upper_quantile(dof * nd, 0.995) / nd,
          detection::chi_square_upper_quantile(dof * nd, 0.005) / nd};
}

TEST(PoseFilter, EnsembleNeesAndNisAtAFixedTimeAreChiSquare) {
  // 400 independent runs of the filter's own model; at step 150 (1.5 s) the position NEES
  // of each run is chi^2_3 and the last NIS chi^2_6: their means lie in the 99 % bands.
  const PoseFilterOptions o;
  constexpr std::size_t kRuns = 400;
  constexpr int kSteps = 150;
  double nees_sum = 0.0, nis_sum = 0.0;
  for (std::size_t run = 0; run < kRuns; ++run) {
    std::mt19937_64 rng(1000 + run);
    Truth x = initial_truth(o, rng);
    PoseFilter f(o);
    FilterUpdate last;
    for (int k = 0; k <= kSteps; ++k) {
      if (k > 0) x.step(kDt, o.accel_psd_mm2_s3, o.angular_accel_psd_rad2_s3, rng);
      last = f.update(k * kDt, measure(x, kSigmaMm, kSigmaRad, rng), kSigmaMm, kSigmaRad);
      ASSERT_TRUE(last.applied);
    }
    nees_sum += position_nees(f, x);
    nis_sum += last.nis;
  }
  const double nees = nees_sum / kRuns, nis = nis_sum / kRuns;
  const auto [nees_lo, nees_hi] = mean_chi2_band(3.0, kRuns);
  const auto [nis_lo, nis_hi] = mean_chi2_band(6.0, kRuns);
  EXPECT_GT(nees, nees_lo);
  EXPECT_LT(nees, nees_hi);
  EXPECT_GT(nis, nis_lo);
  EXPECT_LT(nis, nis_hi);
}

TEST(PoseFilter, TimeAveragedNeesAndNisOverLongRunsAreConsistent) {
  // 4 seeds x 2500 steps at 100 Hz. The NEES of successive steps is correlated, so its time
  // average gets a generous band; the innovations of a consistent filter are white, so the
  // NIS average gets the 99 % band of the mean of n independent chi^2_6.
  const PoseFilterOptions o;
  constexpr int kSteps = 2500, kSkip = 50;
  double nees_sum = 0.0, nis_sum = 0.0;
  std::size_t n = 0;
  for (const std::uint64_t seed : {11u, 12u, 13u, 14u}) {
    std::mt19937_64 rng(seed);
    Truth x = initial_truth(o, rng);
    PoseFilter f(o);
    for (int k = 0; k <= kSteps; ++k) {
      if (k > 0) x.step(kDt, o.accel_psd_mm2_s3, o.angular_accel_psd_rad2_s3, rng);
      const FilterUpdate u = f.update(k * kDt, measure(x, kSigmaMm, kSigmaRad, rng), kSigmaMm, kSigmaRad);
      ASSERT_TRUE(u.applied);
      if (k < kSkip) continue;
      nees_sum += position_nees(f, x);
      nis_sum += u.nis;
      ++n;
    }
  }
  const double nees = nees_sum / static_cast<double>(n), nis = nis_sum / static_cast<double>(n);
  EXPECT_GT(nees, 2.4);
  EXPECT_LT(nees, 3.6);
  const auto [nis_lo, nis_hi] = mean_chi2_band(6.0, n);
  EXPECT_GT(nis, nis_lo) << "n " << n;
  EXPECT_LT(nis, nis_hi) << "n " << n;
}

TEST(PoseFilter, AFilterWithTooLittleProcessNoiseIsInconsistent) {
  // The same data through a filter that assumes 100x less acceleration: its NEES must be
  // far out of the band, showing the consistency tests above can fail.
  const PoseFilterOptions truth_model;
  PoseFilterOptions wrong = truth_model;
  wrong.accel_psd_mm2_s3 /= 100.0;
  std::mt19937_64 rng(21);
  Truth x = initial_truth(truth_model, rng);
  PoseFilter f(wrong);
  double nees_sum = 0.0;
  int n = 0;
  for (int k = 0; k <= 2000; ++k) {
    if (k > 0) x.step(kDt, truth_model.accel_psd_mm2_s3, truth_model.angular_accel_psd_rad2_s3, rng);
    (void)f.update(k * kDt, measure(x, kSigmaMm, kSigmaRad, rng), kSigmaMm, kSigmaRad);
    if (k >= 50) {
      nees_sum += position_nees(f, x);
      ++n;
    }
  }
  EXPECT_GT(nees_sum / n, 6.0);
}

/// Constant-velocity truth: position and orientation at t.
struct ConstantVelocity {
  Eigen::Vector3d p0{10.0, -20.0, -250.0};
  Eigen::Vector3d v{60.0, -25.0, 15.0};  // mm/s
  Eigen::Quaterniond q0 = quaternion_exp(Eigen::Vector3d(0.3, -0.2, 0.1));
  Eigen::Vector3d w{0.2, 0.1, -0.3};  // rad/s

  [[nodiscard]] Pose at(double t) const { return make_pose(quaternion_exp(t * w) * q0, p0 + t * v); }
};

TEST(PoseFilter, ARetrodictedMeasurementGivesTheInOrderEstimate) {
  // EM-like measurements at 100 Hz (sigma 0.5 mm) and optical ones every 5th step
  // (sigma 0.1 mm) measured 30 ms earlier than they arrive. Filter A gets everything in
  // time order, filter B in arrival order (the optical ones retrodicted). With a
  // constant-velocity truth and a small process noise the two estimates agree.
  PoseFilterOptions o;
  o.accel_psd_mm2_s3 = 1.0;
  o.angular_accel_psd_rad2_s3 = 1e-4;
  const ConstantVelocity truth;
  struct Meas {
    double t;
    Pose T;
    double sigma_mm, sigma_rad;
  };
  std::mt19937_64 rng(7);
  std::vector<Meas> arrival;
  for (int k = 0; k <= 300; ++k) {
    const double t = k * kDt;
    arrival.push_back({t,
                       make_pose(quaternion_exp(gaussian3(rng, 0.004)) * truth.at(t).rotation(),
                                 truth.at(t).translation() + gaussian3(rng, 0.5)),
                       0.5, 0.004});
    if (k >= 10 && k % 5 == 0) {
      const double t_opt = t - 0.03;
      arrival.push_back({t_opt,
                         make_pose(quaternion_exp(gaussian3(rng, 0.002)) * truth.at(t_opt).rotation(),
                                   truth.at(t_opt).translation() + gaussian3(rng, 0.1)),
                         0.1, 0.002});
    }
  }
  std::vector<Meas> in_order = arrival;
  std::stable_sort(in_order.begin(), in_order.end(), [](const Meas& a, const Meas& b) { return a.t < b.t; });

  PoseFilter a(o), b(o);
  for (const Meas& m : in_order) ASSERT_TRUE(a.update(m.t, m.T, m.sigma_mm, m.sigma_rad).applied);
  int retrodicted = 0;
  for (const Meas& m : arrival) {
    if (b.initialised() && m.t < b.state().t_s) ++retrodicted;
    ASSERT_TRUE(b.update(m.t, m.T, m.sigma_mm, m.sigma_rad).applied);
  }
  EXPECT_GT(retrodicted, 50);
  const double t_end = 3.0;
  const Pose pa = a.pose_at(t_end), pb = b.pose_at(t_end);
  EXPECT_LT(translation_distance_mm(pa, pb), 0.01);
  EXPECT_LT(rotation_distance_rad(pa, pb), 1e-4);
  EXPECT_LT((a.state().v_mm_s - b.state().v_mm_s).norm(), 0.1);
  EXPECT_NEAR(a.position_sigma_mm(t_end), b.position_sigma_mm(t_end), 0.01 * a.position_sigma_mm(t_end));
  // Both are near the truth (the optical measurements dominate).
  EXPECT_LT(translation_distance_mm(pb, truth.at(t_end)), 0.3);
}

TEST(PoseFilter, ARetrodictedMeasurementObservesThePast) {
  // A single noise-free late measurement of a moving tool: retrodiction compares it with
  // the state L seconds back (p - v L), so it is consistent and barely moves the estimate;
  // compared with the current state it would be a large innovation.
  PoseFilterOptions o;
  o.accel_psd_mm2_s3 = 1.0;
  const ConstantVelocity truth;
  PoseFilter f(o);
  for (int k = 0; k <= 200; ++k) (void)f.update(k * kDt, truth.at(k * kDt), 0.1, 0.002);
  const double now = 200 * kDt, lag = 0.08;
  ASSERT_LE(lag, o.max_lag_s);
  const Pose before = f.pose_at(now);
  const FilterUpdate u = f.update(now - lag, truth.at(now - lag), 0.1, 0.002);
  ASSERT_TRUE(u.applied);
  EXPECT_LT(u.innovation_mm, 0.05) << "v L = " << truth.v.norm() * lag << " mm";
  EXPECT_LT(u.nis, 1.0);
  EXPECT_EQ(f.state().t_s, now) << "retrodiction does not move the filter's time back";
  EXPECT_LT(translation_distance_mm(before, f.pose_at(now)), 0.02);
}

TEST(PoseFilter, ALateMeasurementsInnovationIncludesTheProcessNoiseOfTheLag) {
  // Known answer from the filter's state: y = z - (p - v L), S = H P H^T + sigma^2 + q L^3 / 3
  // with H = [1, -L], for position and rotation; NIS = |y_p|^2 / S_p + |y_r|^2 / S_r.
  const PoseFilterOptions o;
  const ConstantVelocity truth;
  PoseFilter f(o);
  for (int k = 0; k <= 100; ++k) (void)f.update(k * kDt, truth.at(k * kDt), 0.1, 0.002);
  const double now = 100 * kDt, lag = 0.06;
  ASSERT_EQ(f.state().t_s, now);
  const Pose then = truth.at(now - lag);
  const Pose late = make_pose(quaternion_exp(Eigen::Vector3d(0.002, -0.001, 0.0015)) * then.rotation(),
                              then.translation() + Eigen::Vector3d(0.4, -0.2, 0.3));
  const PoseFilterState s = f.state();
  const Eigen::Vector2d h(1.0, -lag);
  const double lag3 = lag * lag * lag / 3.0;
  const Eigen::Vector3d y_p = late.translation() - (s.p_mm - lag * s.v_mm_s);
  const Eigen::Vector3d y_r =
      make_pose(late.rotation() * (quaternion_exp(-lag * s.w_rad_s) * s.q).conjugate(), Eigen::Vector3d::Zero())
          .rotation_vector();
  const double s_p = h.dot(s.P_position * h) + 0.1 * 0.1 + o.accel_psd_mm2_s3 * lag3;
  const double s_r = h.dot(s.P_rotation * h) + 0.002 * 0.002 + o.angular_accel_psd_rad2_s3 * lag3;
  const double expected = y_p.squaredNorm() / s_p + y_r.squaredNorm() / s_r;
  const FilterUpdate t = f.test(now - lag, late, 0.1, 0.002);
  ASSERT_TRUE(t.applied);
  EXPECT_NEAR(t.nis, expected, 1e-9 * expected);
  EXPECT_NEAR(t.innovation_mm, y_p.norm(), 1e-12);
  // The lag's process noise matters here: without it the NIS would be much larger.
  const double without = y_p.squaredNorm() / (s_p - o.accel_psd_mm2_s3 * lag3) +
                         y_r.squaredNorm() / (s_r - o.angular_accel_psd_rad2_s3 * lag3);
  EXPECT_GT(without, 1.5 * expected);
  const FilterUpdate u = f.update(now - lag, late, 0.1, 0.002);
  EXPECT_NEAR(u.nis, expected, 1e-9 * expected);
}

TEST(PoseFilter, AMeasurementOlderThanTheLagLimitIsNotApplied) {
  const PoseFilterOptions o;
  const ConstantVelocity truth;
  PoseFilter f(o);
  for (int k = 0; k <= 50; ++k) (void)f.update(k * kDt, truth.at(k * kDt), 0.1, 0.002);
  const double now = 50 * kDt;
  const PoseFilterState before = f.state();
  const Pose far_off = make_pose(Eigen::Quaterniond::Identity(), Eigen::Vector3d(100.0, 0.0, 0.0));
  const FilterUpdate late = f.update(now - o.max_lag_s - 0.01, far_off, 0.1, 0.002);
  EXPECT_FALSE(late.applied);
  EXPECT_FALSE(f.test(now - o.max_lag_s - 0.01, far_off, 0.1, 0.002).applied);
  EXPECT_EQ(f.state().t_s, before.t_s);
  EXPECT_EQ(f.state().p_mm, before.p_mm);
  EXPECT_EQ(f.state().v_mm_s, before.v_mm_s);
  EXPECT_EQ(f.state().P_position, before.P_position);
  // Just inside the limit it is applied.
  EXPECT_TRUE(f.update(now - o.max_lag_s + 0.01, truth.at(now - o.max_lag_s + 0.01), 0.1, 0.002).applied);
}

TEST(PoseFilter, NonFiniteInputIsNotApplied) {
  PoseFilter f;
  const Pose T = ConstantVelocity{}.at(0.0);
  EXPECT_FALSE(f.update(std::numeric_limits<double>::quiet_NaN(), T, 0.1, 0.002).applied);
  EXPECT_FALSE(f.update(0.0, T, 0.0, 0.002).applied);
  EXPECT_FALSE(f.update(0.0, T, 0.1, std::numeric_limits<double>::quiet_NaN()).applied);
  EXPECT_FALSE(f.initialised());
}

TEST(PoseFilter, TheFirstUpdateInitialisesToTheMeasurement) {
  const PoseFilterOptions o;
  PoseFilter f(o);
  EXPECT_FALSE(f.initialised());
  EXPECT_TRUE(std::isinf(f.position_sigma_mm(0.0)));
  EXPECT_TRUE(std::isinf(f.rotation_sigma_rad(0.0)));
  const Pose T = ConstantVelocity{}.at(1.0);
  const FilterUpdate u = f.update(2.5, T, 0.2, 0.004);
  EXPECT_TRUE(u.applied);
  EXPECT_EQ(u.nis, 0.0);
  ASSERT_TRUE(f.initialised());
  EXPECT_EQ(f.state().t_s, 2.5);
  EXPECT_EQ(f.state().p_mm, T.translation());
  EXPECT_LT(rotation_distance_rad(f.pose_at(2.5), T), 1e-12);
  EXPECT_EQ(f.state().v_mm_s, Eigen::Vector3d::Zero());
  EXPECT_EQ(f.state().w_rad_s, Eigen::Vector3d::Zero());
  EXPECT_DOUBLE_EQ(f.position_sigma_mm(2.5), 0.2);
  EXPECT_DOUBLE_EQ(f.rotation_sigma_rad(2.5), 0.004);
  EXPECT_DOUBLE_EQ(f.state().P_position(1, 1), o.initial_velocity_sigma_mm_s * o.initial_velocity_sigma_mm_s);
  EXPECT_DOUBLE_EQ(f.state().P_rotation(1, 1),
                   o.initial_angular_velocity_sigma_rad_s * o.initial_angular_velocity_sigma_rad_s);
  // Zero velocity: pose_at a later time is the same pose; its sigma grows by the velocity sigma.
  EXPECT_LT(translation_distance_mm(f.pose_at(3.0), T), 1e-12);
  EXPECT_NEAR(f.position_sigma_mm(2.6), std::sqrt(0.04 + 0.01 * 300.0 * 300.0 + o.accel_psd_mm2_s3 * 0.001 / 3.0),
              1e-9);
  f.reset();
  EXPECT_FALSE(f.initialised());
}

TEST(PoseFilter, PredictAndPoseAtExtrapolateWithTheVelocity) {
  const ConstantVelocity truth;
  PoseFilter f;
  for (int k = 0; k <= 300; ++k) (void)f.update(k * kDt, truth.at(k * kDt), 0.1, 0.002);
  const double now = 300 * kDt;
  EXPECT_LT((f.state().v_mm_s - truth.v).norm(), 0.5);
  EXPECT_LT((f.state().w_rad_s - truth.w).norm(), 0.01);

  // pose_at: p + v dt and exp(w dt) R from the filter's own state, not changing it.
  const PoseFilterState s = f.state();
  const Pose ahead = f.pose_at(now + 0.4);
  EXPECT_LT((ahead.translation() - (s.p_mm + 0.4 * s.v_mm_s)).norm(), 1e-9);
  EXPECT_LT(rotation_distance_rad(ahead, make_pose(quaternion_exp(0.4 * s.w_rad_s) * s.q, s.p_mm)), 1e-9);
  EXPECT_EQ(f.state().t_s, now);
  EXPECT_EQ(f.state().p_mm, s.p_mm);
  // ... and near the truth there (within 24 mm of motion).
  EXPECT_LT(translation_distance_mm(ahead, truth.at(now + 0.4)), 0.5);
  EXPECT_LT(rotation_distance_rad(ahead, truth.at(now + 0.4)), 0.01);
  // An earlier time is not extrapolated backwards by pose_at or predict.
  EXPECT_EQ(f.pose_at(now - 0.1).translation(), s.p_mm);
  f.predict(now - 0.1);
  EXPECT_EQ(f.state().t_s, now);

  // predict moves the state: the same pose as pose_at, a larger covariance.
  f.predict(now + 0.4);
  EXPECT_EQ(f.state().t_s, now + 0.4);
  EXPECT_LT(translation_distance_mm(f.pose_at(now + 0.4), ahead), 1e-9);
  EXPECT_GT(f.state().P_position(0, 0), s.P_position(0, 0));
  EXPECT_NEAR(std::sqrt(f.state().P_position(0, 0)), PoseFilter(f).position_sigma_mm(now + 0.4), 1e-12);
  EXPECT_GT(f.position_sigma_mm(now + 1.0), f.position_sigma_mm(now + 0.5));
}

TEST(PoseFilter, TestReportsTheUpdateWithoutApplyingIt) {
  const ConstantVelocity truth;
  PoseFilter f;
  for (int k = 0; k <= 100; ++k) (void)f.update(k * kDt, truth.at(k * kDt), 0.1, 0.002);
  const Pose off = make_pose(truth.at(1.01).rotation(), truth.at(1.01).translation() + Eigen::Vector3d(0.3, 0, 0));
  const PoseFilterState before = f.state();
  const FilterUpdate t = f.test(1.01, off, 0.1, 0.002);
  EXPECT_EQ(f.state().p_mm, before.p_mm);
  EXPECT_EQ(f.state().t_s, before.t_s);
  const FilterUpdate u = f.update(1.01, off, 0.1, 0.002);
  EXPECT_TRUE(t.applied);
  EXPECT_NEAR(t.nis, u.nis, 1e-9);
  EXPECT_NEAR(t.innovation_mm, u.innovation_mm, 1e-12);
  EXPECT_NEAR(u.innovation_mm, 0.3, 0.02);
  EXPECT_FALSE(PoseFilter().test(0.0, off, 0.1, 0.002).applied) << "nothing to test against";
}

TEST(PoseFilter, OptionsAreValidatedNamingTheField) {
  EXPECT_TRUE(validate(PoseFilterOptions{}));
  PoseFilterOptions o;
  o.max_lag_s = 0.0;
  ASSERT_FALSE(validate(o));
  EXPECT_NE(validate(o).error().message.find("max_lag_s 0"), std::string::npos);
  o = {};
  o.accel_psd_mm2_s3 = std::numeric_limits<double>::quiet_NaN();
  ASSERT_FALSE(validate(o));
  EXPECT_NE(validate(o).error().message.find("accel_psd_mm2_s3"), std::string::npos);
  o = {};
  o.initial_angular_velocity_sigma_rad_s = -1.0;
  EXPECT_NE(validate(o).error().message.find("initial_angular_velocity_sigma_rad_s -1"), std::string::npos);
}

}  // namespace
}  // namespace hybridtrack::fusion
