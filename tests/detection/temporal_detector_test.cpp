#include "hybridtrack/detection/temporal_detector.hpp"

#include <gtest/gtest.h>

#include "detection_fixtures.hpp"

#include <Eigen/Geometry>
#include <cmath>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "hybridtrack/detection/quantiles.hpp"

namespace hybridtrack::detection {
namespace {

using hybridtrack::detection::testing::plate;
using hybridtrack::detection::testing::random_unit;

using hybridtrack::detection::testing::random_rotation;
using hybridtrack::detection::testing::binomial_tolerance;

// --- Helpers ---------------------------------------------------------------------------------
// The emitter is at the origin of the snapshot frame: a sensor's range is its distance from it.

RigidBody single() {
  return RigidBody{"Probe", {"s0"}, {Eigen::Vector3d::Zero()}, {}};
}

/// Readings of `body` at pose (q, t_body): T * p_sensor_in_body + N(0, sigma(range)^2 I) per
/// axis when `rng` is given, range = true distance from the origin.
std::vector<SensorReading> readings_at(const RigidBody& body, const Eigen::Quaterniond& q,
                                       const Eigen::Vector3d& t_body, const NoiseModel& noise, std::mt19937_64* rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  std::vector<SensorReading> out(body.p_sensor_in_body_mm.size());
  for (std::size_t i = 0; i < out.size(); ++i) {
    const Eigen::Vector3d p_true = q * body.p_sensor_in_body_mm[i] + t_body;
    out[i].valid = true;
    out[i].range_mm = p_true.norm();
    out[i].p_mm = p_true;
    if (rng != nullptr) out[i].p_mm += noise.sigma_mm(p_true.norm()) * Eigen::Vector3d(n(*rng), n(*rng), n(*rng));
  }
  return out;
}

/// One reading of a single sensor at p (noise-free), range = |p|.
std::vector<SensorReading> one(const Eigen::Vector3d& p) {
  std::vector<SensorReading> out(1);
  out[0].valid = true;
  out[0].p_mm = p;
  out[0].range_mm = p.norm();
  return out;
}

Decision feed(TemporalDetector& det, double t_s, const std::vector<SensorReading>& readings) {
  return det.evaluate(BodySnapshot{t_s, readings, std::nullopt});
}

std::unique_ptr<TemporalDetector> make_temporal(const RigidBody& body, const TemporalOptions& options = {}) {
  auto r = TemporalDetector::create(body, options);
  EXPECT_TRUE(r) << r.error().message;
  return std::move(*r);
}

double k_chi3(double alpha) {
  return std::sqrt(chi_square_upper_quantile(3.0, alpha));
}

// --- Known answers ---------------------------------------------------------------------------

TEST(Temporal, NameAndUnit) {
  auto det = make_temporal(plate());
  EXPECT_EQ(det->name(), "temporal");
  EXPECT_EQ(det->unit(), "mm");
}

TEST(Temporal, ConstantVelocityIsPredictedExactlyFromTheThirdReading) {
  auto det = make_temporal(single());
  const Eigen::Vector3d p0(10.0, 200.0, -30.0), v(120.0, -50.0, 30.0);  // mm, mm/s
  // Uneven spacing: r = dt / dt_prev = 2, then 0.5.
  const double times[] = {0.0, 0.01, 0.03, 0.04, 0.05};
  for (int j = 0; j < 5; ++j) {
    const Decision d = feed(*det, times[j], one(p0 + v * times[j]));
    EXPECT_EQ(d.evaluated, j >= 2) << j;
    EXPECT_FALSE(d.distorted) << j;
    if (j >= 2) {
      EXPECT_NEAR(d.statistic, 0.0, 1e-9) << j;
      EXPECT_GT(d.threshold, 0.0);
      EXPECT_TRUE(std::isnan(d.error_estimate_mm));
    } else {
      EXPECT_TRUE(std::isnan(d.statistic));
    }
  }
}

TEST(Temporal, ThresholdIsTheNoiseOfThePredictionPlusTheAccelerationAllowance) {
  TemporalOptions o;
  o.threshold.false_alarm_rate = 0.01;
  o.max_acceleration_mm_s2 = 2000.0;
  auto det = make_temporal(single(), o);
  // Three readings at three ranges (sigmas differ), dt_prev = 0.01 s, dt = 0.02 s: r = 2.
  std::vector<SensorReading> r = one(Eigen::Vector3d(0.0, 300.0, 0.0));
  ASSERT_FALSE(feed(*det, 0.00, r).evaluated);
  r[0].range_mm = 350.0;
  ASSERT_FALSE(feed(*det, 0.01, r).evaluated);
  r[0].range_mm = 400.0;
  const Decision d = feed(*det, 0.03, r);
  ASSERT_TRUE(d.evaluated);
  const double s = o.noise.sigma_mm(400.0), s1 = o.noise.sigma_mm(350.0), s2 = o.noise.sigma_mm(300.0);
  const double variance = s * s + 9.0 * s1 * s1 + 4.0 * s2 * s2;  // (1 + r)^2 = 9, r^2 = 4
  const double allowance = 0.5 * 2000.0 * 0.02 * (0.02 + 0.01);   // 0.6 mm
  EXPECT_NEAR(d.threshold, k_chi3(0.01) * std::sqrt(variance) + allowance, 1e-9);
  EXPECT_NEAR(d.statistic, 0.0, 1e-9);

  // Equal sigmas and even spacing: V = 6 sigma^2; chi2_{0.99}(3) = 11.345.
  auto det2 = make_temporal(single(), o);
  std::vector<SensorReading> q = one(Eigen::Vector3d(0.0, 305.0, 0.0));
  (void)feed(*det2, 0.0, q);
  (void)feed(*det2, 0.025, q);
  const Decision d2 = feed(*det2, 0.05, q);
  EXPECT_NEAR(d2.threshold, std::sqrt(11.3449) * std::sqrt(6.0) * o.noise.sigma_ref_mm + 0.5 * 2000.0 * 0.025 * 0.05,
              1e-4);
}

TEST(Temporal, ConstantAccelerationAtTheLimitIsAllowed) {
  // Noise-free path with constant acceleration a: the constant-velocity prediction is off by
  // exactly a dt (dt + dt_prev) / 2 (twice a dt^2 / 2 at even spacing).
  TemporalOptions o;
  o.max_acceleration_mm_s2 = 2000.0;
  const Eigen::Vector3d p0(0.0, 150.0, 0.0), v(100.0, 0.0, 0.0), dir(0.0, 0.0, 1.0);
  for (const double scale : {1.0, 1.2}) {
    auto det = make_temporal(single(), o);
    const double a = scale * 2000.0;
    Decision d;
    for (const double t : {0.0, 0.025, 0.05}) d = feed(*det, t, one(p0 + v * t + 0.5 * a * t * t * dir));
    ASSERT_TRUE(d.evaluated);
    const double bias = 0.5 * a * 0.025 * 0.05;  // 1.25 mm at the limit
    EXPECT_NEAR(d.statistic, bias, 1e-9);
    EXPECT_NEAR(d.statistic, 2.0 * 0.5 * a * 0.025 * 0.025, 1e-9);
    // At 150 mm the noise part of the threshold is ~0.18 mm.
    EXPECT_EQ(d.distorted, scale > 1.0) << scale;
  }
}

TEST(Temporal, DisplacedSensorFires) {
  // Body at 150 mm, sensors within 201 mm (sigma <= 0.054 mm): the threshold at 40 Hz is
  // <= 1.72 mm (0.47 noise + 1.25 acceleration); a 3 mm jump of one sensor always fires.
  const NoiseModel noise;
  auto det = make_temporal(plate());
  std::mt19937_64 rng(41);
  const int trials = 2000;
  int fired = 0;
  for (int s = 0; s < trials; ++s) {
    det->reset();
    const Eigen::Quaterniond q = random_rotation(rng);
    const Eigen::Vector3d c = 150.0 * random_unit(rng), v = 200.0 * random_unit(rng);
    Decision d;
    for (int j = 0; j < 3; ++j) {
      const double t = 0.025 * j;
      auto readings = readings_at(plate(), q, c + v * t, noise, &rng);
      if (j == 2) readings[static_cast<std::size_t>(s % 2)].p_mm += 3.0 * random_unit(rng);
      d = feed(*det, t, readings);
    }
    ASSERT_TRUE(d.evaluated);
    fired += d.distorted ? 1 : 0;
  }
  EXPECT_EQ(fired, trials);
}

TEST(Temporal, ImpossibleSpeedFires) {
  for (const double speed : {900.0, 1100.0}) {
    for (const double limit : {1000.0, std::numeric_limits<double>::infinity()}) {
      TemporalOptions o;
      o.max_speed_mm_s = limit;
      auto det = make_temporal(single(), o);
      Decision d;
      for (const double t : {0.0, 0.025, 0.05}) d = feed(*det, t, one(Eigen::Vector3d(speed * t, 150.0, 0.0)));
      ASSERT_TRUE(d.evaluated);
      const bool too_fast = speed > limit;
      EXPECT_EQ(d.distorted, too_fast) << speed << " " << limit;
      if (too_fast) {  // the speed test leads: step, and max_speed * dt + the two readings' noise step
        const double s1 = o.noise.sigma_mm(Eigen::Vector3d(speed * 0.025, 150.0, 0.0).norm());
        const double s2 = o.noise.sigma_mm(Eigen::Vector3d(speed * 0.05, 150.0, 0.0).norm());
        const double allowance = std::sqrt(chi_square_upper_quantile(3.0, kSpeedTestNoiseRate) * (s1 * s1 + s2 * s2));
        EXPECT_NEAR(d.statistic, speed * 0.025, 1e-9);
        EXPECT_NEAR(d.threshold, limit * 0.025 + allowance, 1e-9);
      } else {  // the prediction test is reported: error 0
        EXPECT_NEAR(d.statistic, 0.0, 1e-9);
        EXPECT_GT(d.threshold, 0.0);
      }
    }
  }
  // A 30 mm jump in 25 ms fails both tests: the prediction test is reported.
  auto det = make_temporal(single());
  (void)feed(*det, 0.0, one(Eigen::Vector3d(0.0, 150.0, 0.0)));
  (void)feed(*det, 0.025, one(Eigen::Vector3d(0.0, 150.0, 0.0)));
  const Decision d = feed(*det, 0.05, one(Eigen::Vector3d(0.0, 150.0, 30.0)));
  EXPECT_TRUE(d.distorted);
  EXPECT_NEAR(d.statistic, 30.0, 1e-9);
  EXPECT_LT(d.threshold, 2.0);
}

TEST(Temporal, FixedThresholdIsAPlainMillimetreRule) {
  TemporalOptions o;
  o.threshold.fixed = 1.0;
  for (const double jump : {0.9, 1.1}) {
    for (const double range : {150.0, 450.0}) {  // the threshold ignores range, spacing, acceleration
      auto det = make_temporal(single(), o);
      (void)feed(*det, 0.0, one(Eigen::Vector3d(0.0, range, 0.0)));
      (void)feed(*det, 0.01, one(Eigen::Vector3d(1.0, range, 0.0)));
      const Decision d = feed(*det, 0.03, one(Eigen::Vector3d(3.0, range, jump)));
      ASSERT_TRUE(d.evaluated);
      EXPECT_DOUBLE_EQ(d.threshold, 1.0);
      EXPECT_NEAR(d.statistic, jump, 1e-9);
      EXPECT_EQ(d.distorted, jump > 1.0);
    }
  }
}

// --- History ---------------------------------------------------------------------------------

TEST(Temporal, GapDropsTheHistory) {
  auto det = make_temporal(single());  // max_gap_s 0.1
  const Eigen::Vector3d v(100.0, 0.0, 0.0), p0(0.0, 200.0, 0.0);
  EXPECT_FALSE(feed(*det, 0.0, one(p0)).evaluated);
  EXPECT_FALSE(feed(*det, 0.025, one(p0 + 0.025 * v)).evaluated);
  // 0.175 s later, 40 mm off the old line: not judged, the history restarts here.
  EXPECT_FALSE(feed(*det, 0.2, one(p0 + 0.2 * v + Eigen::Vector3d(0.0, 0.0, 40.0))).evaluated);
  EXPECT_FALSE(feed(*det, 0.225, one(p0 + 0.225 * v + Eigen::Vector3d(0.0, 0.0, 40.0))).evaluated);
  const Decision d = feed(*det, 0.25, one(p0 + 0.25 * v + Eigen::Vector3d(0.0, 0.0, 40.0)));
  EXPECT_TRUE(d.evaluated);
  EXPECT_FALSE(d.distorted);
  EXPECT_NEAR(d.statistic, 0.0, 1e-9);
  // A gap of exactly max_gap_s is kept.
  EXPECT_TRUE(feed(*det, 0.35, one(p0 + 0.35 * v + Eigen::Vector3d(0.0, 0.0, 40.0))).evaluated);
}

TEST(Temporal, NonIncreasingTimeResetsThatSensorsHistory) {
  auto det = make_temporal(plate());
  const Eigen::Quaterniond q = Eigen::Quaterniond::Identity();
  const NoiseModel noise;
  const Eigen::Vector3d c(0.0, 200.0, 0.0), v(100.0, 0.0, 0.0);
  for (const double t : {0.0, 0.025}) (void)feed(*det, t, readings_at(plate(), q, c + v * t, noise, nullptr));
  EXPECT_TRUE(feed(*det, 0.05, readings_at(plate(), q, c + v * 0.05, noise, nullptr)).evaluated);

  // The same time again with a 20 mm jump: not judged (would fire), history restarts.
  const Eigen::Vector3d jump(0.0, 0.0, 20.0);
  Decision d = feed(*det, 0.05, readings_at(plate(), q, c + v * 0.05 + jump, noise, nullptr));
  EXPECT_FALSE(d.evaluated);
  EXPECT_FALSE(d.distorted);
  // An earlier time: restarts again.
  d = feed(*det, 0.04, readings_at(plate(), q, c + v * 0.04 + jump, noise, nullptr));
  EXPECT_FALSE(d.evaluated);
  d = feed(*det, 0.065, readings_at(plate(), q, c + v * 0.065 + jump, noise, nullptr));
  EXPECT_FALSE(d.evaluated);
  d = feed(*det, 0.09, readings_at(plate(), q, c + v * 0.09 + jump, noise, nullptr));
  EXPECT_TRUE(d.evaluated);
  EXPECT_FALSE(d.distorted);
  EXPECT_NEAR(d.statistic, 0.0, 1e-9);  // judged against the new history, not the old line

  // A NaN time also restarts.
  d = feed(*det, std::numeric_limits<double>::quiet_NaN(), readings_at(plate(), q, c, noise, nullptr));
  EXPECT_FALSE(d.evaluated);
}

TEST(Temporal, OnlyThatSensorIsReset) {
  // Sensor 0 gets a time-consistent history; sensor 1 is invalid for one snapshot, so the
  // per-sensor state differs. Then a non-increasing time resets both, each on its own.
  auto det = make_temporal(plate());
  const NoiseModel noise;
  const Eigen::Quaterniond q = Eigen::Quaterniond::Identity();
  const Eigen::Vector3d c(0.0, 200.0, 0.0), v(100.0, 0.0, 0.0);
  auto at = [&](double t) { return readings_at(plate(), q, c + v * t, noise, nullptr); };
  (void)feed(*det, 0.0, at(0.0));
  auto r = at(0.025);
  r[1].valid = false;  // sensor 1 has one reading of history, sensor 0 two
  (void)feed(*det, 0.025, r);
  Decision d = feed(*det, 0.05, at(0.05));  // only sensor 0 is tested
  EXPECT_TRUE(d.evaluated);
  d = feed(*det, 0.075, at(0.075));  // both tested
  EXPECT_TRUE(d.evaluated);
  // Sensor 0 invalid, sensor 1 comes at a non-increasing time: sensor 1 restarts.
  r = at(0.075);
  r[0].valid = false;
  d = feed(*det, 0.075, r);
  EXPECT_FALSE(d.evaluated);
  // Sensor 0 keeps its history (0.05, 0.075) and is tested; sensor 1 has one reading.
  r = at(0.1);
  r[1].p_mm.z() += 20.0;  // not judged: sensor 1 lacks history
  d = feed(*det, 0.1, r);
  EXPECT_TRUE(d.evaluated);
  EXPECT_FALSE(d.distorted);
}

TEST(Temporal, InvalidReadingKeepsTheHistory) {
  auto det = make_temporal(single());
  const Eigen::Vector3d p0(0.0, 200.0, 0.0), v(100.0, 20.0, 0.0);
  (void)feed(*det, 0.0, one(p0));
  (void)feed(*det, 0.025, one(p0 + 0.025 * v));
  std::vector<SensorReading> invalid = one(Eigen::Vector3d(0.0, 0.0, 0.0));
  invalid[0].valid = false;
  EXPECT_FALSE(feed(*det, 0.05, invalid).evaluated);
  std::vector<SensorReading> nan_pos = one(Eigen::Vector3d(0.0, 0.0, 0.0));
  nan_pos[0].p_mm.x() = std::numeric_limits<double>::quiet_NaN();
  EXPECT_FALSE(feed(*det, 0.06, nan_pos).evaluated);
  // Predicted over r = 0.05 / 0.025 = 2 from the two kept readings.
  const Decision d = feed(*det, 0.075, one(p0 + 0.075 * v));
  EXPECT_TRUE(d.evaluated);
  EXPECT_NEAR(d.statistic, 0.0, 1e-9);
}

TEST(Temporal, ResetForgetsAll) {
  auto det = make_temporal(plate());
  const NoiseModel noise;
  const Eigen::Quaterniond q = Eigen::Quaterniond::Identity();
  const Eigen::Vector3d c(0.0, 200.0, 0.0);
  for (const double t : {0.0, 0.025}) (void)feed(*det, t, readings_at(plate(), q, c, noise, nullptr));
  det->reset();
  // Far off the old position, but there is no history to compare with.
  EXPECT_FALSE(
      feed(*det, 0.05, readings_at(plate(), q, c + Eigen::Vector3d(30.0, 0.0, 0.0), noise, nullptr)).evaluated);
  EXPECT_FALSE(
      feed(*det, 0.075, readings_at(plate(), q, c + Eigen::Vector3d(30.0, 0.0, 0.0), noise, nullptr)).evaluated);
  EXPECT_TRUE(feed(*det, 0.1, readings_at(plate(), q, c + Eigen::Vector3d(30.0, 0.0, 0.0), noise, nullptr)).evaluated);
}

TEST(Temporal, WrongSensorCountIsNotEvaluatedAndLeavesTheHistory) {
  auto det = make_temporal(plate());
  const NoiseModel noise;
  const Eigen::Quaterniond q = Eigen::Quaterniond::Identity();
  const Eigen::Vector3d c(0.0, 200.0, 0.0);
  for (const double t : {0.0, 0.025}) (void)feed(*det, t, readings_at(plate(), q, c, noise, nullptr));
  const auto three =
      readings_at(RigidBody{"x", {"a", "b", "c"}, {c, c, c}, {}}, q, Eigen::Vector3d::Zero(), noise, nullptr);
  EXPECT_FALSE(feed(*det, 0.04, three).evaluated);
  EXPECT_TRUE(feed(*det, 0.05, readings_at(plate(), q, c, noise, nullptr)).evaluated);
}

TEST(Temporal, SidakShareFollowsTheSensorsTested) {
  TemporalOptions o;
  o.max_acceleration_mm_s2 = 0.0;
  const NoiseModel noise;
  const Eigen::Quaterniond q = Eigen::Quaterniond::Identity();
  const Eigen::Vector3d c(0.0, 305.0, 0.0);
  auto r = readings_at(plate(), q, c, noise, nullptr);
  for (auto& s : r) s.range_mm = 305.0;  // every sigma = sigma_ref: V = 6 sigma_ref^2
  const double sd = std::sqrt(6.0) * noise.sigma_ref_mm;
  for (const bool both : {true, false}) {
    auto det = make_temporal(plate(), o);
    (void)feed(*det, 0.0, r);
    (void)feed(*det, 0.025, r);
    auto last = r;
    last[1].valid = both;
    const Decision d = feed(*det, 0.05, last);
    ASSERT_TRUE(d.evaluated);
    // Two sensors tested: alpha' = 1 - sqrt(1 - alpha) each; one: the whole alpha.
    const double alpha = both ? 1.0 - std::sqrt(0.99) : 0.01;
    EXPECT_NEAR(d.threshold, k_chi3(alpha) * sd, 1e-9) << both;
  }
}

// --- Monte-Carlo false-alarm rate ------------------------------------------------------------

/// Fraction of distortion-free three-reading sequences (random orientation, random spacing,
/// constant velocity plus an acceleration of at most `max_accel`) that fire on the third.
double false_alarm_rate(TemporalDetector& det, const RigidBody& body, double range_mm, double max_accel, int samples,
                        std::uint64_t seed) {
  const NoiseModel noise;
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> spacing(0.01, 0.04), speed(0.0, 300.0), accel(0.0, max_accel);
  int fired = 0;
  for (int s = 0; s < samples; ++s) {
    det.reset();
    const Eigen::Quaterniond q = random_rotation(rng);
    const Eigen::Vector3d c = range_mm * random_unit(rng);
    const Eigen::Vector3d v = speed(rng) * random_unit(rng), a = accel(rng) * random_unit(rng);
    const double t1 = spacing(rng);
    const double t2 = t1 + spacing(rng);
    Decision d;
    for (const double t : {0.0, t1, t2}) {
      d = feed(det, t, readings_at(body, q, c + v * t + 0.5 * a * t * t, noise, &rng));
    }
    EXPECT_TRUE(d.evaluated);
    fired += d.distorted ? 1 : 0;
  }
  return static_cast<double>(fired) / samples;
}

TEST(Temporal, FalseAlarmRateMatchesAlphaOnConstantVelocityPaths) {
  TemporalOptions o;
  o.threshold.false_alarm_rate = 0.01;
  o.max_acceleration_mm_s2 = 0.0;                              // constant velocity: no allowance
  o.max_speed_mm_s = std::numeric_limits<double>::infinity();  // the speed test is outside alpha
  auto det = make_temporal(plate(), o);
  const int samples = 20000;
  std::uint64_t seed = 300;
  for (const double range : {150.0, 305.0, 450.0}) {
    const double rate = false_alarm_rate(*det, plate(), range, 0.0, samples, ++seed);
    EXPECT_NEAR(rate, 0.01, binomial_tolerance(0.01, samples)) << "range " << range;
    std::printf("[ measured ] temporal plate, constant velocity, range %.0f mm: %.4f\n", range, rate);
  }
}

TEST(Temporal, FalseAlarmRateWithinTheAccelerationBoundIsAtMostAlpha) {
  // Defaults (A = 2000 mm/s^2, 1000 mm/s) on paths accelerating at up to A; the allowance
  // makes the test conservative, most at short range where it dwarfs the noise.
  TemporalOptions o;
  o.threshold.false_alarm_rate = 0.01;
  auto det = make_temporal(plate(), o);
  const int samples = 20000;
  for (const double range : {150.0, 305.0}) {
    const double rate = false_alarm_rate(*det, plate(), range, 2000.0, samples, 400 + static_cast<int>(range));
    EXPECT_LE(rate, 0.01 + binomial_tolerance(0.01, samples)) << "range " << range;
    std::printf("[ measured ] temporal plate, |a| <= 2000 mm/s^2, defaults, range %.0f mm: %.4f\n", range, rate);
  }
  // Without the allowance the same paths fire far more often than alpha at short range.
  TemporalOptions no_allowance = o;
  no_allowance.max_acceleration_mm_s2 = 0.0;
  auto det0 = make_temporal(plate(), no_allowance);
  EXPECT_GT(false_alarm_rate(*det0, plate(), 150.0, 2000.0, 5000, 499), 0.1);
}

// --- Invalid options -------------------------------------------------------------------------

TEST(Temporal, RejectsInvalidOptions) {
  const auto message = [](const RigidBody& body, const TemporalOptions& o) {
    auto r = TemporalDetector::create(body, o);
    return r ? std::string("accepted") : r.error().message;
  };
  TemporalOptions o;
  EXPECT_EQ(message(plate(), o), "accepted");
  o.threshold.false_alarm_rate = 1.5;
  EXPECT_NE(message(plate(), o).find("false_alarm_rate 1.5 is outside (0, 1)"), std::string::npos);
  o = {};
  o.threshold.fixed = -2.0;
  EXPECT_NE(message(plate(), o).find("threshold.fixed -2"), std::string::npos);
  o = {};
  o.max_acceleration_mm_s2 = -1.0;
  EXPECT_NE(message(plate(), o).find("max_acceleration_mm_s2 -1"), std::string::npos);
  o.max_acceleration_mm_s2 = std::numeric_limits<double>::infinity();
  EXPECT_NE(message(plate(), o).find("max_acceleration_mm_s2 inf"), std::string::npos);
  o = {};
  o.max_speed_mm_s = 0.0;
  EXPECT_NE(message(plate(), o).find("max_speed_mm_s 0"), std::string::npos);
  o.max_speed_mm_s = std::numeric_limits<double>::quiet_NaN();
  EXPECT_NE(message(plate(), o).find("max_speed_mm_s nan"), std::string::npos);
  o.max_speed_mm_s = std::numeric_limits<double>::infinity();
  EXPECT_EQ(message(plate(), o), "accepted");
  o = {};
  o.max_gap_s = 0.0;
  EXPECT_NE(message(plate(), o).find("max_gap_s 0"), std::string::npos);
  o = {};
  o.noise.sigma_floor_mm = -0.1;
  EXPECT_NE(message(plate(), o).find("noise.sigma_floor_mm -0.1"), std::string::npos);
  o = {};
  o.noise.sigma_ref_mm = std::numeric_limits<double>::infinity();
  EXPECT_NE(message(plate(), o).find("noise.sigma_ref_mm inf"), std::string::npos);
  EXPECT_NE(message(RigidBody{"Empty", {}, {}, {}}, {}).find("no sensor positions"), std::string::npos);
  RigidBody mismatched = plate();
  mismatched.sensors.pop_back();
  EXPECT_NE(message(mismatched, {}).find("names 1 sensors but gives 2 positions"), std::string::npos);
}

}  // namespace
}  // namespace hybridtrack::detection
