#include "hybridtrack/detection/pair_distance_detector.hpp"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <array>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <new>
#include <random>
#include <string>
#include <vector>

#include "detection_fixtures.hpp"
#include "hybridtrack/core/numbers.hpp"
#include "hybridtrack/detection/quantiles.hpp"
#include "support/allocation_probe.hpp"

namespace hybridtrack::detection {
namespace {

using hybridtrack::detection::testing::random_rotation;
using hybridtrack::detection::testing::random_unit;
using hybridtrack::detection::testing::snapshot_of;
using hybridtrack::detection::testing::binomial_tolerance;

/// The paper's plate (two sensors 103 mm apart) with its origin off their midpoint.
RigidBody offset_plate() {
  RigidBody body;
  body.name = "Plate";
  body.sensors = {"s0", "s1"};
  body.p_sensor_in_body_mm = {Eigen::Vector3d(-20.0, 0.0, -5.0), Eigen::Vector3d(83.0, 0.0, -5.0)};
  return body;
}

/// Exact readings of `body` placed at rotation q with its centroid at `centroid_frame`.
std::vector<SensorReading> rigid_readings(const RigidBody& body, const Eigen::Quaterniond& q,
                                          const Eigen::Vector3d& centroid_frame) {
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  for (const auto& p : body.p_sensor_in_body_mm) c += p;
  c /= static_cast<double>(body.p_sensor_in_body_mm.size());
  std::vector<SensorReading> out;
  for (const auto& p : body.p_sensor_in_body_mm) {
    SensorReading s;
    s.valid = true;
    s.p_mm = q * (p - c) + centroid_frame;
    s.range_mm = s.p_mm.norm();
    out.push_back(s);
  }
  return out;
}

TEST(PairDistanceDetector, KnownDistanceComesFromTheGeometry) {
  auto det = PairDistanceDetector::create(offset_plate());
  ASSERT_TRUE(det) << det.error().message;
  EXPECT_DOUBLE_EQ((*det)->known_distance_mm(), 103.0);
  EXPECT_EQ((*det)->name(), "pair-distance");
  EXPECT_EQ((*det)->unit(), "mm");
}

TEST(PairDistanceDetector, PaperPlateFiresForA2mmStretchNotForRigidMotion) {
  auto det = PairDistanceDetector::create(offset_plate());
  ASSERT_TRUE(det) << det.error().message;
  std::mt19937_64 rng(1);
  for (int trial = 0; trial < 200; ++trial) {
    const Eigen::Quaterniond q = random_rotation(rng);
    const Eigen::Vector3d centre = 305.0 * random_unit(rng);
    auto readings = rigid_readings(offset_plate(), q, centre);
    const Decision rigid = (*det)->evaluate(snapshot_of(readings));
    ASSERT_TRUE(rigid.evaluated);
    EXPECT_LT(rigid.statistic, 1e-9);
    EXPECT_FALSE(rigid.distorted);
    EXPECT_NEAR((*det)->last_distance_mm(), 103.0, 1e-9);

    // Stretch: sensor 1 moves 2 mm away from sensor 0 along the line between them.
    const Eigen::Vector3d u = (readings[1].p_mm - readings[0].p_mm).normalized();
    readings[1].p_mm += 2.0 * u;
    const Decision stretched = (*det)->evaluate(snapshot_of(readings));
    ASSERT_TRUE(stretched.evaluated);
    EXPECT_NEAR(stretched.statistic, 2.0, 1e-9);
    EXPECT_TRUE(stretched.distorted) << "threshold " << stretched.threshold;
  }
}

TEST(PairDistanceDetector, NoiseThresholdIsTwoSidedNormalOfBothSigmas) {
  PairDistanceOptions options;
  options.threshold.false_alarm_rate = 0.01;
  auto det = PairDistanceDetector::create(offset_plate(), options);
  ASSERT_TRUE(det) << det.error().message;
  auto readings = rigid_readings(offset_plate(), Eigen::Quaterniond::Identity(), Eigen::Vector3d(0, 0, 300));
  readings[0].range_mm = 200.0;
  readings[1].range_mm = 400.0;
  const Decision d = (*det)->evaluate(snapshot_of(readings));
  ASSERT_TRUE(d.evaluated);
  const double s_ref = 0.5 / std::sqrt(3.0);
  const double s0 = std::max(0.02, s_ref * std::pow(200.0 / 305.0, 4.0));
  const double s1 = s_ref * std::pow(400.0 / 305.0, 4.0);
  EXPECT_NEAR(d.threshold, 2.5758293035489004 * std::sqrt(s0 * s0 + s1 * s1), 1e-9);
  // The same at 305 mm: 2.576 * sqrt(2) * 0.2887 = 1.052 mm.
  readings[0].range_mm = readings[1].range_mm = 305.0;
  EXPECT_NEAR((*det)->evaluate(snapshot_of(readings)).threshold, 1.0516, 1e-4);
}

TEST(PairDistanceDetector, FixedThresholdReproducesThePapersRule) {
  for (const double fixed : {0.5, 1.0, 2.0}) {
    PairDistanceOptions options;
    options.threshold.fixed = fixed;
    auto det = PairDistanceDetector::create(offset_plate(), options);
    ASSERT_TRUE(det) << det.error().message;
    for (const double change : {-1.1 * fixed, -0.9 * fixed, 0.9 * fixed, 1.1 * fixed}) {
      auto readings = rigid_readings(offset_plate(), Eigen::Quaterniond::Identity(), Eigen::Vector3d(0, 0, 300));
      readings[1].p_mm.x() += change;                       // sensors lie on the x axis of the body
      readings[0].range_mm = readings[1].range_mm = 900.0;  // the noise model must not matter
      const Decision d = (*det)->evaluate(snapshot_of(readings));
      ASSERT_TRUE(d.evaluated);
      EXPECT_NEAR(d.statistic, std::abs(change), 1e-9);  // eq. 4
      EXPECT_DOUBLE_EQ(d.threshold, fixed);
      EXPECT_EQ(d.distorted, std::abs(change) > fixed) << "change " << change;
    }
  }
}

TEST(PairDistanceDetector, KnownDistanceOverridesTheGeometry) {
  PairDistanceOptions options;
  options.known_distance_mm = 100.0;
  auto det = PairDistanceDetector::create(offset_plate(), options);
  ASSERT_TRUE(det) << det.error().message;
  EXPECT_DOUBLE_EQ((*det)->known_distance_mm(), 100.0);
  const auto readings = rigid_readings(offset_plate(), Eigen::Quaterniond::Identity(), Eigen::Vector3d(0, 0, 300));
  const Decision d = (*det)->evaluate(snapshot_of(readings));
  EXPECT_NEAR(d.statistic, 3.0, 1e-9);
  EXPECT_TRUE(d.distorted);

  // Given directly, no positions are needed.
  RigidBody names_only;
  names_only.sensors = {"a", "b", "c"};
  options.sensor_i = 2;
  options.sensor_j = 0;
  auto det2 = PairDistanceDetector::create(names_only, options);
  ASSERT_TRUE(det2) << det2.error().message;
  std::vector<SensorReading> r(3);
  r[0].valid = r[2].valid = true;  // sensor 1 is not part of the pair
  r[0].p_mm = Eigen::Vector3d(0, 0, 200);
  r[2].p_mm = Eigen::Vector3d(60, 80, 200);
  const Decision d2 = (*det2)->evaluate(snapshot_of(r));
  ASSERT_TRUE(d2.evaluated);
  EXPECT_NEAR(d2.statistic, 0.0, 1e-12);
}

TEST(PairDistanceDetector, UsesTheChosenPairOfAThreeSensorBody) {
  RigidBody stylus;
  stylus.sensors = {"a", "b", "c"};
  stylus.p_sensor_in_body_mm = {Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(80, 0, 0), Eigen::Vector3d(30, 60, 0)};
  PairDistanceOptions options;
  options.sensor_i = 1;
  options.sensor_j = 2;
  auto det = PairDistanceDetector::create(stylus, options);
  ASSERT_TRUE(det) << det.error().message;
  EXPECT_NEAR((*det)->known_distance_mm(), std::hypot(50.0, 60.0), 1e-12);
  auto readings = rigid_readings(stylus, Eigen::Quaterniond::Identity(), Eigen::Vector3d(0, 0, 250));
  readings[0].p_mm.x() += 10.0;  // not in the pair
  EXPECT_FALSE((*det)->evaluate(snapshot_of(readings)).distorted);
  readings[2].p_mm += 3.0 * (readings[2].p_mm - readings[1].p_mm).normalized();
  const Decision d = (*det)->evaluate(snapshot_of(readings));
  EXPECT_NEAR(d.statistic, 3.0, 1e-9);
  EXPECT_TRUE(d.distorted);
}

TEST(PairDistanceDetector, MissingInputsAreNotEvaluated) {
  auto det = PairDistanceDetector::create(offset_plate());
  ASSERT_TRUE(det) << det.error().message;
  auto readings = rigid_readings(offset_plate(), Eigen::Quaterniond::Identity(), Eigen::Vector3d(0, 0, 300));
  readings[1].p_mm.x() += 20.0;  // grossly distorted: only missing data may silence it
  ASSERT_TRUE((*det)->evaluate(snapshot_of(readings)).distorted);

  for (const std::size_t which : {0u, 1u}) {
    auto r = readings;
    r[which].valid = false;
    const Decision d = (*det)->evaluate(snapshot_of(r));
    EXPECT_FALSE(d.evaluated);
    EXPECT_FALSE(d.distorted);
    EXPECT_TRUE(std::isnan(d.statistic));
    EXPECT_TRUE(std::isnan((*det)->last_distance_mm()));
  }
  auto nan_position = readings;
  nan_position[0].p_mm.y() = kNaN;
  EXPECT_FALSE((*det)->evaluate(snapshot_of(nan_position)).evaluated);

  auto too_many = readings;
  too_many.push_back(readings[0]);
  EXPECT_FALSE((*det)->evaluate(snapshot_of(too_many)).evaluated);
  EXPECT_FALSE((*det)->evaluate(BodySnapshot{}).evaluated);

  // A missing range takes the noise floor: the strictest threshold.
  auto no_range = readings;
  no_range[0].range_mm = no_range[1].range_mm = kNaN;
  const Decision d = (*det)->evaluate(snapshot_of(no_range));
  ASSERT_TRUE(d.evaluated);
  EXPECT_NEAR(d.threshold, 2.5758293035489004 * std::sqrt(2.0) * 0.02, 1e-9);
}

TEST(PairDistanceDetector, RejectsInvalidOptions) {
  const auto message_of = [](const RigidBody& body, const PairDistanceOptions& options) -> std::string {
    auto det = PairDistanceDetector::create(body, options);
    return det ? std::string("<created>") : det.error().message;
  };
  PairDistanceOptions o;
  o.sensor_j = 2;
  EXPECT_NE(message_of(offset_plate(), o).find("(0, 2) is out of range"), std::string::npos)
      << message_of(offset_plate(), o);
  o = {};
  o.sensor_i = 5;
  EXPECT_NE(message_of(offset_plate(), o).find("out of range"), std::string::npos);
  o = {};
  o.sensor_j = 0;
  EXPECT_NE(message_of(offset_plate(), o).find("(0, 0)"), std::string::npos) << message_of(offset_plate(), o);

  RigidBody coincident = offset_plate();
  coincident.p_sensor_in_body_mm[1] = coincident.p_sensor_in_body_mm[0];
  EXPECT_NE(message_of(coincident, {}).find("coincide"), std::string::npos) << message_of(coincident, {});
  auto err = PairDistanceDetector::create(coincident);
  ASSERT_FALSE(err);
  EXPECT_EQ(err.error().code, ErrorCode::Degenerate);

  for (const double d0 : {0.0, -5.0, kNaN, std::numeric_limits<double>::infinity()}) {
    o = {};
    o.known_distance_mm = d0;
    EXPECT_NE(message_of(offset_plate(), o).find("known_distance_mm"), std::string::npos) << d0;
  }
  RigidBody no_geometry = offset_plate();
  no_geometry.p_sensor_in_body_mm.clear();
  EXPECT_NE(message_of(no_geometry, {}).find("0 sensor positions for 2 sensors"), std::string::npos)
      << message_of(no_geometry, {});
  RigidBody nan_geometry = offset_plate();
  nan_geometry.p_sensor_in_body_mm[0].z() = kNaN;
  EXPECT_NE(message_of(nan_geometry, {}).find("NaN"), std::string::npos);

  o = {};
  o.threshold.fixed = -1.0;
  EXPECT_NE(message_of(offset_plate(), o).find("threshold.fixed -1"), std::string::npos)
      << message_of(offset_plate(), o);
  o.threshold.fixed = kNaN;
  EXPECT_NE(message_of(offset_plate(), o).find("threshold.fixed nan"), std::string::npos)
      << message_of(offset_plate(), o);
  for (const double alpha : {0.0, 1.0, 1.5, -0.1, kNaN}) {
    o = {};
    o.threshold.false_alarm_rate = alpha;
    EXPECT_NE(message_of(offset_plate(), o).find("is outside (0, 1)"), std::string::npos) << alpha;
  }
  o = {};
  o.threshold.false_alarm_rate = 1.5;
  EXPECT_NE(message_of(offset_plate(), o).find("false_alarm_rate 1.5 is outside (0, 1)"), std::string::npos);
  o = {};
  o.noise.sigma_ref_mm = 0.0;
  EXPECT_NE(message_of(offset_plate(), o).find("noise.sigma_ref_mm 0"), std::string::npos)
      << message_of(offset_plate(), o);
  o = {};
  o.noise.range_ref_mm = -1.0;
  EXPECT_NE(message_of(offset_plate(), o).find("noise.range_ref_mm -1"), std::string::npos);
  o = {};
  o.noise.sigma_floor_mm = 0.0;
  EXPECT_NE(message_of(offset_plate(), o).find("noise.sigma_floor_mm 0"), std::string::npos);
  o = {};
  o.noise.exponent = kNaN;
  EXPECT_NE(message_of(offset_plate(), o).find("noise.exponent"), std::string::npos);

  // The paper's range of fixed thresholds is accepted.
  o = {};
  o.threshold.fixed = 0.5;
  EXPECT_EQ(message_of(offset_plate(), o), "<created>");
}

/// Distortion-free plate readings at `range` (centroid distance from the emitter), each
/// sensor with Gaussian noise of the noise model's sigma at its own range.
double measured_false_alarm_rate(PairDistanceDetector& det, const NoiseModel& noise, double range_mm, int samples,
                                 std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> gauss(0.0, 1.0);
  int fired = 0;
  for (int s = 0; s < samples; ++s) {
    auto readings = rigid_readings(offset_plate(), random_rotation(rng), range_mm * random_unit(rng));
    for (auto& r : readings) {
      const double sigma = noise.sigma_mm(r.range_mm);
      r.p_mm += sigma * Eigen::Vector3d(gauss(rng), gauss(rng), gauss(rng));
    }
    const Decision d = det.evaluate(snapshot_of(readings));
    EXPECT_TRUE(d.evaluated);
    if (d.distorted) ++fired;
  }
  return static_cast<double>(fired) / static_cast<double>(samples);
}

TEST(PairDistanceDetector, DistortionFreeReadingsFireAtTheConfiguredRate) {
  constexpr int kSamples = 20000;
  for (const double alpha : {0.01, 0.05}) {
    PairDistanceOptions options;
    options.threshold.false_alarm_rate = alpha;
    auto det = PairDistanceDetector::create(offset_plate(), options);
    ASSERT_TRUE(det) << det.error().message;
    std::uint64_t seed = 100;
    for (const double range : {150.0, 305.0, 450.0}) {
      const double rate = measured_false_alarm_rate(**det, options.noise, range, kSamples, ++seed);
      std::printf("[ measured ] pair-distance alpha %.2f range %.0f mm: false-alarm rate %.4f\n", alpha, range, rate);
      EXPECT_NEAR(rate, alpha, binomial_tolerance(alpha, kSamples)) << "range " << range;
    }
  }
}

TEST(PairDistanceDetector, EvaluateDoesNotAllocate) {
  auto det = PairDistanceDetector::create(offset_plate());
  ASSERT_TRUE(det) << det.error().message;
  const auto readings = rigid_readings(offset_plate(), Eigen::Quaterniond::Identity(), Eigen::Vector3d(0, 0, 300));
  const BodySnapshot snap = snapshot_of(readings);
  {
    const long before = hybridtrack::testing::allocations.load();
    int* volatile probe = new int(1);
    delete probe;
    ASSERT_GT(hybridtrack::testing::allocations.load(), before) << "the allocation probe does not count";
  }
  const long before = hybridtrack::testing::allocations.load();
  bool any = false;
  for (int i = 0; i < 100; ++i) any |= (*det)->evaluate(snap).distorted;
  EXPECT_EQ(hybridtrack::testing::allocations.load(), before);
  EXPECT_FALSE(any);
}

}  // namespace
}  // namespace hybridtrack::detection
