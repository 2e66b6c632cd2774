#include "hybridtrack/detection/optical_cross_check_detector.hpp"

#include <gtest/gtest.h>

#include "detection_fixtures.hpp"

#include <Eigen/Geometry>
#include <cmath>
#include <cstdio>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "hybridtrack/detection/quantiles.hpp"

namespace hybridtrack::detection {
namespace {

using hybridtrack::detection::testing::plate;
using hybridtrack::detection::testing::random_unit;
using hybridtrack::detection::testing::stylus;

using hybridtrack::detection::testing::binomial_tolerance;

// --- Rigid-body Monte-Carlo helpers -------------------------------------------------------
// The emitter is at the origin of the snapshot frame, so a sensor's range is its distance
// from the origin; the optical frame and the EM frame coincide (registration is identity).

/// A uniformly random rotation with the body origin at `range_mm` from the emitter.
Pose random_pose_at_range(std::mt19937_64& rng, double range_mm) {
  std::normal_distribution<double> n(0.0, 1.0);
  Eigen::Quaterniond q(n(rng), n(rng), n(rng), n(rng));
  q.normalize();
  return *Pose::from_quaternion(q, range_mm * random_unit(rng));
}

/// Readings T * p_sensor_in_body + N(0, sigma(range)^2 I), range = true distance from the origin.
std::vector<SensorReading> noisy_readings(const RigidBody& body, const Pose& T_frame_body, const NoiseModel& noise,
                                          std::mt19937_64& rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  std::vector<SensorReading> out(body.p_sensor_in_body_mm.size());
  for (std::size_t i = 0; i < out.size(); ++i) {
    const Eigen::Vector3d p_true = T_frame_body * body.p_sensor_in_body_mm[i];
    const double sigma = noise.sigma_mm(p_true.norm());
    out[i].valid = true;
    out[i].range_mm = p_true.norm();
    out[i].p_mm = p_true + sigma * Eigen::Vector3d(n(rng), n(rng), n(rng));
  }
  return out;
}

/// The optical pose: the true pose with its translation perturbed by N(0, sigma^2 I) (the
/// simplest model of optical error at the body's points: the same offset at every sensor).
Pose optical_pose(const Pose& T_true, double optical_sigma_mm, std::mt19937_64& rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  const Eigen::Vector3d dt = optical_sigma_mm * Eigen::Vector3d(n(rng), n(rng), n(rng));
  return *Pose::from_quaternion(T_true.rotation(), T_true.translation() + dt);
}

/// Fraction of distortion-free snapshots that fire at one range.
double false_alarm_rate(OpticalCrossCheckDetector& detector, const RigidBody& body, const NoiseModel& noise,
                        double optical_sigma_mm, double range_mm, int samples, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  int fired = 0;
  for (int s = 0; s < samples; ++s) {
    const Pose T = random_pose_at_range(rng, range_mm);
    const auto readings = noisy_readings(body, T, noise, rng);
    const BodySnapshot snap{0.0, readings, optical_pose(T, optical_sigma_mm, rng)};
    const Decision d = detector.evaluate(snap);
    EXPECT_TRUE(d.evaluated);
    fired += d.distorted ? 1 : 0;
  }
  return static_cast<double>(fired) / samples;
}

std::unique_ptr<OpticalCrossCheckDetector> make_cross_check(const RigidBody& body,
                                                            const OpticalCrossCheckOptions& options = {}) {
  auto r = OpticalCrossCheckDetector::create(body, options);
  EXPECT_TRUE(r) << r.error().message;
  return std::move(*r);
}

/// Noise-free readings at the pose, at the given ranges (range_mm is what the noise model sees).
std::vector<SensorReading> exact_readings(const RigidBody& body, const Pose& T) {
  std::vector<SensorReading> out(body.p_sensor_in_body_mm.size());
  for (std::size_t i = 0; i < out.size(); ++i) {
    out[i].valid = true;
    out[i].p_mm = T * body.p_sensor_in_body_mm[i];
    out[i].range_mm = out[i].p_mm.norm();
  }
  return out;
}

// --- Known answers ---------------------------------------------------------------------------

TEST(OpticalCrossCheck, NameAndUnit) {
  auto det = make_cross_check(plate());
  EXPECT_EQ(det->name(), "optical-cross-check");
  EXPECT_EQ(det->unit(), "mm");
}

TEST(OpticalCrossCheck, AgreeingReadingsGiveZero) {
  auto det = make_cross_check(stylus());
  const Pose T = *Pose::from_rotation_vector(Eigen::Vector3d(0.3, -0.2, 1.1), Eigen::Vector3d(10.0, 300.0, -40.0));
  const auto readings = exact_readings(stylus(), T);
  const Decision d = det->evaluate(BodySnapshot{0.0, readings, T});
  EXPECT_TRUE(d.evaluated);
  EXPECT_FALSE(d.distorted);
  EXPECT_NEAR(d.statistic, 0.0, 1e-9);
  EXPECT_NEAR(d.error_estimate_mm, 0.0, 1e-9);
  EXPECT_GT(d.threshold, 0.0);
}

TEST(OpticalCrossCheck, ThresholdFollowsTheNoiseModelWithSidakSplit) {
  OpticalCrossCheckOptions o;
  o.threshold.false_alarm_rate = 0.01;
  o.optical_sigma_mm = 0.1;
  o.calibration_residual_mm = 0.25;
  auto det = make_cross_check(plate(), o);
  // Both sensors at 305 mm from the emitter: sigma_em = sigma_ref.
  const Pose T = *Pose::from_rotation_vector(Eigen::Vector3d::Zero(), Eigen::Vector3d(0.0, 0.0, 0.0));
  std::vector<SensorReading> readings = exact_readings(plate(), T);
  for (auto& r : readings) r.range_mm = 305.0;
  const Decision d = det->evaluate(BodySnapshot{0.0, readings, T});
  const double alpha2 = 1.0 - std::sqrt(0.99);  // Sidak share for two sensors
  const double sigma = std::sqrt(o.noise.sigma_ref_mm * o.noise.sigma_ref_mm + 0.01);
  EXPECT_NEAR(d.threshold, std::sqrt(chi_square_upper_quantile(3.0, alpha2)) * sigma + 0.25, 1e-12);
  // Sidak share 0.0050126 ~ 0.005, chi2_{0.995}(3) = 12.838 (tables).
  EXPECT_NEAR(chi_square_upper_quantile(3.0, 0.005), 12.8382, 1e-4);
  EXPECT_NEAR(d.threshold, std::sqrt(12.8382) * sigma + 0.25, 1e-3);

  // One sensor invalid: the whole alpha goes to the other one, chi2_{0.99}(3) = 11.345.
  readings[1].valid = false;
  const Decision d1 = det->evaluate(BodySnapshot{0.0, readings, T});
  EXPECT_TRUE(d1.evaluated);
  EXPECT_NEAR(d1.threshold, std::sqrt(11.3449) * sigma + 0.25, 1e-4);
}

TEST(OpticalCrossCheck, MissingRangeGetsTheNoiseFloor) {
  OpticalCrossCheckOptions o;
  o.optical_sigma_mm = 0.0;
  auto det = make_cross_check(plate(), o);
  const Pose T;
  std::vector<SensorReading> readings = exact_readings(plate(), T);
  for (auto& r : readings) r.range_mm = std::numeric_limits<double>::quiet_NaN();
  const Decision d = det->evaluate(BodySnapshot{0.0, readings, T});
  const double k = std::sqrt(chi_square_upper_quantile(3.0, 1.0 - std::sqrt(0.99)));
  EXPECT_NEAR(d.threshold, k * o.noise.sigma_floor_mm, 1e-12);
}

TEST(OpticalCrossCheck, DisplacedSensorFiresAndMeasuresTheError) {
  auto det = make_cross_check(plate());
  const Pose T = *Pose::from_rotation_vector(Eigen::Vector3d(0.0, 0.5, 0.0), Eigen::Vector3d(0.0, 305.0, 0.0));
  std::vector<SensorReading> readings = exact_readings(plate(), T);
  readings[1].p_mm += Eigen::Vector3d(0.0, 3.0, 0.0);
  const Decision d = det->evaluate(BodySnapshot{0.0, readings, T});
  EXPECT_TRUE(d.evaluated);
  EXPECT_TRUE(d.distorted);
  EXPECT_NEAR(d.statistic, 3.0, 1e-9);
  EXPECT_NEAR(d.error_estimate_mm, 3.0, 1e-9);
  EXPECT_LT(d.threshold, 3.0);
}

TEST(OpticalCrossCheck, AnOlderOpticalFrameIsJudgedOnTheReadingsAtItsTimeOnceAndHeld) {
  // Causal use: the frame at t = 1.0 is judged against the readings interpolated to its time
  // (agreeing), not the cycle's own (the sensor displaced since); the next cycles with the
  // same frame get the same decision, and a new frame is judged anew.
  auto det = make_cross_check(plate());
  const Pose T = *Pose::from_rotation_vector(Eigen::Vector3d(0.0, 0.5, 0.0), Eigen::Vector3d(0.0, 305.0, 0.0));
  const std::vector<SensorReading> at_frame = exact_readings(plate(), T);
  std::vector<SensorReading> now = at_frame;
  now[1].p_mm += Eigen::Vector3d(0.0, 3.0, 0.0);
  BodySnapshot snap{1.004, now, T};
  snap.t_optical_s = 1.0;
  snap.sensors_at_optical = at_frame;
  const Decision first = det->evaluate(snap);
  EXPECT_TRUE(first.evaluated);
  EXPECT_FALSE(first.distorted);
  EXPECT_NEAR(first.statistic, 0.0, 1e-9);
  snap.t_s = 1.008;
  snap.sensors_at_optical = now;  // would fire if it were judged again
  const Decision held = det->evaluate(snap);
  EXPECT_FALSE(held.distorted) << "the same frame's decision, held";
  EXPECT_EQ(held.statistic, first.statistic);
  snap.t_optical_s = 1.017;  // the next frame, against readings with the displaced sensor
  const Decision next = det->evaluate(snap);
  EXPECT_TRUE(next.distorted);
  EXPECT_NEAR(next.statistic, 3.0, 1e-9);
  det->reset();
  snap.t_optical_s = 1.0;
  snap.sensors_at_optical = at_frame;
  EXPECT_FALSE(det->evaluate(snap).distorted) << "reset forgets the held frame";
}

TEST(OpticalCrossCheck, DisplacedSensorFiresUnderNoise) {
  const NoiseModel noise;
  auto det = make_cross_check(stylus());
  std::mt19937_64 rng(21);
  int fired = 0;
  const int trials = 2000;
  for (int s = 0; s < trials; ++s) {
    const Pose T = random_pose_at_range(rng, 250.0);
    auto readings = noisy_readings(stylus(), T, noise, rng);
    readings[static_cast<std::size_t>(s % 3)].p_mm += 3.0 * random_unit(rng);
    fired += det->evaluate(BodySnapshot{0.0, readings, optical_pose(T, 0.1, rng)}).distorted ? 1 : 0;
  }
  // Sensors within 250 +- 60 mm of the emitter: sigma <= 0.3 mm, thresholds <= 1.2 mm; a 3 mm
  // error is > 6 sigma beyond them.
  EXPECT_EQ(fired, trials);
}

TEST(OpticalCrossCheck, ReportsTheSensorWithTheLargestRatio) {
  OpticalCrossCheckOptions o;
  o.optical_sigma_mm = 0.0;
  auto det = make_cross_check(plate(), o);
  const Pose T;
  std::vector<SensorReading> readings = exact_readings(plate(), T);
  readings[0].range_mm = 450.0;  // sigma 1.37 mm: threshold ~4.9 mm
  readings[1].range_mm = 150.0;  // sigma at the floor: threshold ~0.07 mm
  const double k = std::sqrt(chi_square_upper_quantile(3.0, 1.0 - std::sqrt(0.99)));
  const double t0 = k * o.noise.sigma_mm(450.0);
  const double t1 = k * o.noise.sigma_mm(150.0);

  // Sensor 0 has the larger error, sensor 1 the larger ratio: sensor 1 fires.
  readings[0].p_mm.x() += 2.0;
  readings[1].p_mm.x() += 1.0;
  Decision d = det->evaluate(BodySnapshot{0.0, readings, T});
  EXPECT_TRUE(d.distorted);
  EXPECT_NEAR(d.statistic, 1.0, 1e-9);
  EXPECT_NEAR(d.threshold, t1, 1e-12);
  EXPECT_NEAR(d.error_estimate_mm, 2.0, 1e-9);

  // Neither exceeds its own threshold; the largest ratio is still sensor 1's.
  readings[1].p_mm.x() = 51.5 + 0.5 * t1;
  d = det->evaluate(BodySnapshot{0.0, readings, T});
  EXPECT_FALSE(d.distorted);
  EXPECT_NEAR(d.statistic, 0.5 * t1, 1e-9);
  EXPECT_NEAR(d.threshold, t1, 1e-12);
  EXPECT_LE(d.statistic, d.threshold);
  EXPECT_NEAR(d.error_estimate_mm, 2.0, 1e-9);
  EXPECT_LT(2.0, t0);
}

TEST(OpticalCrossCheck, FixedThresholdIsAPlainMillimetreRule) {
  OpticalCrossCheckOptions o;
  o.threshold.fixed = 1.0;  // the paper's 1.0 mm error criterion
  auto det = make_cross_check(plate(), o);
  for (const double range : {150.0, 305.0, 600.0}) {
    const Pose T = *Pose::from_rotation_vector(Eigen::Vector3d(0.1, 0.2, 0.3), Eigen::Vector3d(0.0, 0.0, range));
    std::vector<SensorReading> readings = exact_readings(plate(), T);
    readings[0].p_mm.z() += 0.9;
    Decision d = det->evaluate(BodySnapshot{0.0, readings, T});
    EXPECT_FALSE(d.distorted) << range;
    EXPECT_DOUBLE_EQ(d.threshold, 1.0);
    EXPECT_NEAR(d.statistic, 0.9, 1e-9);
    readings[1].p_mm.z() -= 1.1;
    d = det->evaluate(BodySnapshot{0.0, readings, T});
    EXPECT_TRUE(d.distorted) << range;
    EXPECT_NEAR(d.statistic, 1.1, 1e-9);
    EXPECT_DOUBLE_EQ(d.threshold, 1.0);
  }
}

// --- Monte-Carlo false-alarm rate ------------------------------------------------------------

TEST(OpticalCrossCheck, FalseAlarmRateMatchesAlphaWithIndependentSensors) {
  // Exact optical pose and optical_sigma 0: the sensors' errors are independent, so the Sidak
  // split is exact and the rate is alpha at every range.
  const NoiseModel noise;
  OpticalCrossCheckOptions o;
  o.optical_sigma_mm = 0.0;
  o.threshold.false_alarm_rate = 0.01;
  auto det = make_cross_check(plate(), o);
  const int samples = 20000;
  std::uint64_t seed = 100;
  for (const double range : {150.0, 305.0, 450.0}) {
    const double rate = false_alarm_rate(*det, plate(), noise, 0.0, range, samples, ++seed);
    EXPECT_NEAR(rate, 0.01, binomial_tolerance(0.01, samples)) << "range " << range;
    std::printf("[ measured ] optical-cross-check plate, independent, range %.0f mm: %.4f\n", range, rate);
  }
}

TEST(OpticalCrossCheck, FalseAlarmRateWithOpticalNoiseIsAtMostAlpha) {
  // The optical error is shared by all sensors (correlated errors): the Sidak split is then
  // conservative. Where EM noise dominates (450 mm) the rate is still close to alpha; near
  // the emitter (150 mm, EM sigma at the floor) the sensors' errors are nearly identical and
  // the rate falls towards alpha / 3.
  const NoiseModel noise;
  OpticalCrossCheckOptions o;
  o.optical_sigma_mm = 0.1;
  o.threshold.false_alarm_rate = 0.01;
  auto det = make_cross_check(stylus(), o);
  const int samples = 20000;
  const double tol = binomial_tolerance(0.01, samples);
  const double far = false_alarm_rate(*det, stylus(), noise, 0.1, 450.0, samples, 201);
  EXPECT_NEAR(far, 0.01, tol);
  const double near = false_alarm_rate(*det, stylus(), noise, 0.1, 150.0, samples, 202);
  EXPECT_LE(near, 0.01 + tol);
  EXPECT_GE(near, 0.01 / 3.0 - binomial_tolerance(0.01 / 3.0, samples));
  const double mid = false_alarm_rate(*det, stylus(), noise, 0.1, 305.0, samples, 203);
  EXPECT_LE(mid, 0.01 + tol);
  std::printf("[ measured ] optical-cross-check stylus, optical sigma 0.1: 150 mm %.4f, 305 mm %.4f, 450 mm %.4f\n",
              near, mid, far);
}

TEST(OpticalCrossCheck, CalibrationResidualAbsorbsABias) {
  // Every reading off by a fixed 0.4 mm (the calibration's residual): without the allowance
  // the detector fires far too often; with calibration_residual_mm 0.4 it stays within alpha.
  const NoiseModel noise;
  OpticalCrossCheckOptions strict;
  strict.optical_sigma_mm = 0.0;
  OpticalCrossCheckOptions allowed = strict;
  allowed.calibration_residual_mm = 0.4;
  auto det_strict = make_cross_check(plate(), strict);
  auto det_allowed = make_cross_check(plate(), allowed);
  std::mt19937_64 rng(31);
  const int samples = 20000;
  int fired_strict = 0, fired_allowed = 0;
  for (int s = 0; s < samples; ++s) {
    const Pose T = random_pose_at_range(rng, 250.0);
    auto readings = noisy_readings(plate(), T, noise, rng);
    for (auto& r : readings) r.p_mm += 0.4 * random_unit(rng);
    const BodySnapshot snap{0.0, readings, T};
    fired_strict += det_strict->evaluate(snap).distorted ? 1 : 0;
    fired_allowed += det_allowed->evaluate(snap).distorted ? 1 : 0;
  }
  EXPECT_LE(static_cast<double>(fired_allowed) / samples, 0.01 + binomial_tolerance(0.01, samples));
  EXPECT_GT(static_cast<double>(fired_strict) / samples, 0.1);
}

// --- Missing inputs and invalid options -------------------------------------------------------

TEST(OpticalCrossCheck, NotEvaluatedWithoutWhatItNeeds) {
  auto det = make_cross_check(plate());
  const Pose T = *Pose::from_rotation_vector(Eigen::Vector3d::Zero(), Eigen::Vector3d(0.0, 300.0, 0.0));
  std::vector<SensorReading> readings = exact_readings(plate(), T);
  readings[0].p_mm.x() += 50.0;  // would fire if evaluated

  Decision d = det->evaluate(BodySnapshot{0.0, readings, std::nullopt});
  EXPECT_FALSE(d.evaluated);
  EXPECT_FALSE(d.distorted);
  EXPECT_TRUE(std::isnan(d.statistic));
  EXPECT_TRUE(std::isnan(d.error_estimate_mm));

  std::vector<SensorReading> invalid = readings;
  for (auto& r : invalid) r.valid = false;
  d = det->evaluate(BodySnapshot{0.0, invalid, T});
  EXPECT_FALSE(d.evaluated);
  EXPECT_FALSE(d.distorted);

  // A "valid" reading with a NaN position counts as invalid.
  std::vector<SensorReading> nan_pos = readings;
  nan_pos[0].p_mm.x() = std::numeric_limits<double>::quiet_NaN();
  nan_pos[1].valid = false;
  d = det->evaluate(BodySnapshot{0.0, nan_pos, T});
  EXPECT_FALSE(d.evaluated);

  // Wrong sensor count for the body.
  d = det->evaluate(BodySnapshot{0.0, std::span<const SensorReading>(readings).first(1), T});
  EXPECT_FALSE(d.evaluated);

  // One valid sensor is enough, and the displaced one is seen.
  readings[1].valid = false;
  d = det->evaluate(BodySnapshot{0.0, readings, T});
  EXPECT_TRUE(d.evaluated);
  EXPECT_TRUE(d.distorted);
}

TEST(OpticalCrossCheck, RejectsInvalidOptions) {
  const auto message = [](const RigidBody& body, const OpticalCrossCheckOptions& o) {
    auto r = OpticalCrossCheckDetector::create(body, o);
    return r ? std::string("accepted") : r.error().message;
  };
  OpticalCrossCheckOptions o;
  EXPECT_EQ(message(plate(), o), "accepted");

  o = {};
  o.threshold.false_alarm_rate = 1.5;
  EXPECT_NE(message(plate(), o).find("false_alarm_rate 1.5 is outside (0, 1)"), std::string::npos);
  o.threshold.false_alarm_rate = 0.0;
  EXPECT_NE(message(plate(), o).find("false_alarm_rate 0"), std::string::npos);
  o.threshold.fixed = 1.0;  // checked with a fixed threshold too (one rule for every detector)
  EXPECT_NE(message(plate(), o).find("false_alarm_rate 0"), std::string::npos);

  o = {};
  o.threshold.fixed = -1.0;
  EXPECT_NE(message(plate(), o).find("threshold.fixed -1"), std::string::npos);
  o.threshold.fixed = std::numeric_limits<double>::quiet_NaN();
  EXPECT_NE(message(plate(), o).find("threshold.fixed nan"), std::string::npos);

  o = {};
  o.optical_sigma_mm = -0.1;
  EXPECT_NE(message(plate(), o).find("optical_sigma_mm -0.1"), std::string::npos);
  o = {};
  o.calibration_residual_mm = std::numeric_limits<double>::infinity();
  EXPECT_NE(message(plate(), o).find("calibration_residual_mm inf"), std::string::npos);
  o = {};
  o.noise.sigma_ref_mm = 0.0;
  EXPECT_NE(message(plate(), o).find("noise.sigma_ref_mm 0"), std::string::npos);
  o = {};
  o.noise.range_ref_mm = -3.0;
  EXPECT_NE(message(plate(), o).find("noise.range_ref_mm -3"), std::string::npos);
  o = {};
  o.noise.exponent = std::numeric_limits<double>::quiet_NaN();
  EXPECT_NE(message(plate(), o).find("noise.exponent nan"), std::string::npos);
  o = {};
  o.noise.sigma_floor_mm = 0.0;
  EXPECT_NE(message(plate(), o).find("noise.sigma_floor_mm 0"), std::string::npos);

  RigidBody empty{"Empty", {}, {}, {}};
  EXPECT_NE(message(empty, {}).find("no sensor positions"), std::string::npos);
  RigidBody mismatched = plate();
  mismatched.sensors.push_back("s2");
  EXPECT_NE(message(mismatched, {}).find("names 3 sensors but gives 2 positions"), std::string::npos);
  RigidBody nan_body = plate();
  nan_body.p_sensor_in_body_mm[1].y() = std::numeric_limits<double>::quiet_NaN();
  EXPECT_NE(message(nan_body, {}).find("sensor 1 ('s1') is not finite"), std::string::npos);
}


// --- The smoothed part ---------------------------------------------------------------------

/// Fraction of snapshots that fire on a still plate at 305 mm whose sensor 0 carries a
/// constant `bias_mm` error (0: distortion-free), over `samples` cycles at 144 Hz.
double still_plate_alarm_rate(OpticalCrossCheckDetector& det, double bias_mm, int samples, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  const RigidBody body = plate();
  const Pose T = *Pose::from_quaternion(Eigen::Quaterniond::Identity(), Eigen::Vector3d(0.0, 0.0, 305.0));
  NoiseModel noise;
  int fired = 0;
  for (int s = 0; s < samples; ++s) {
    auto readings = noisy_readings(body, T, noise, rng);
    readings[0].p_mm.x() += bias_mm;
    const BodySnapshot snap{s / 144.0, readings, optical_pose(T, 0.1, rng)};
    fired += det.evaluate(snap).distorted ? 1 : 0;
  }
  return static_cast<double>(fired) / samples;
}

TEST(OpticalCrossCheck, SmoothingSeesASteadyBiasTheRawTestMostlyMisses) {
  OpticalCrossCheckOptions raw;
  raw.optical_sigma_mm = 0.1;
  OpticalCrossCheckOptions smooth = raw;
  smooth.smoothing = 0.2;
  auto a = make_cross_check(plate(), raw);
  auto b = make_cross_check(plate(), smooth);
  const double raw_rate = still_plate_alarm_rate(*a, 1.0, 2000, 5);
  const double smooth_rate = still_plate_alarm_rate(*b, 1.0, 2000, 5);
  std::printf("[ measured ] 1.0 mm steady bias at 305 mm: raw %.4f, smoothed (lambda 0.2) %.4f\n", raw_rate,
              smooth_rate);
  EXPECT_LT(raw_rate, 0.5);
  EXPECT_GT(smooth_rate, 0.95);
}

TEST(OpticalCrossCheck, SmoothingKeepsTheFalseAlarmRateAtMostAlpha) {
  OpticalCrossCheckOptions o;
  o.optical_sigma_mm = 0.1;
  o.smoothing = 0.2;
  auto det = make_cross_check(plate(), o);
  constexpr int kSamples = 40000;
  const double rate = still_plate_alarm_rate(*det, 0.0, kSamples, 6);
  std::printf("[ measured ] smoothed cross-check, still plate at 305 mm: false-alarm rate %.4f (alpha 0.01)\n", rate);
  EXPECT_LE(rate, 0.01 + binomial_tolerance(0.01, kSamples));
  EXPECT_GT(rate, 0.001);  // the test is not switched off
}

TEST(OpticalCrossCheck, SmoothedMeanStartsAgainAfterAGapAndAfterReset) {
  OpticalCrossCheckOptions o;
  o.smoothing = 0.2;
  o.max_gap_s = 0.1;
  auto det = make_cross_check(plate(), o);
  const Pose T = *Pose::from_quaternion(Eigen::Quaterniond::Identity(), Eigen::Vector3d(0.0, 0.0, 305.0));
  auto biased = exact_readings(plate(), T);
  biased[0].p_mm.x() += 1.2;  // below the raw threshold, above the settled smoothed one
  const auto exact = exact_readings(plate(), T);
  Decision d;
  for (int s = 0; s < 60; ++s) d = det->evaluate(BodySnapshot{s / 144.0, biased, T});
  EXPECT_TRUE(d.distorted) << d.statistic << " " << d.threshold;
  const double settled = d.threshold;
  // After a 0.2 s gap the mean starts from the new reading with f = 1: the raw threshold.
  d = det->evaluate(BodySnapshot{60 / 144.0 + 0.2, exact, T});
  EXPECT_FALSE(d.distorted);
  EXPECT_GT(d.threshold, settled);
  det->reset();
  d = det->evaluate(BodySnapshot{1.0, biased, T});
  EXPECT_FALSE(d.distorted) << "a single 1.2 mm error is within the raw threshold";
}

TEST(OpticalCrossCheck, RejectsSmoothingOutsideItsDomain) {
  for (const double lambda : {0.0, -0.1, 1.5, std::numeric_limits<double>::quiet_NaN()}) {
    OpticalCrossCheckOptions o;
    o.smoothing = lambda;
    auto r = OpticalCrossCheckDetector::create(plate(), o);
    ASSERT_FALSE(r) << lambda;
    EXPECT_NE(r.error().message.find("smoothing"), std::string::npos);
  }
  OpticalCrossCheckOptions o;
  o.max_gap_s = 0.0;
  EXPECT_FALSE(OpticalCrossCheckDetector::create(plate(), o));
}

}  // namespace
}  // namespace hybridtrack::detection
