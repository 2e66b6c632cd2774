#include "hybridtrack/detection/shape_detector.hpp"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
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
#include "hybridtrack/detection/pair_distance_detector.hpp"
#include "hybridtrack/detection/quantiles.hpp"
#include "hybridtrack/registration/point_registration.hpp"
#include "support/allocation_probe.hpp"

namespace hybridtrack::detection {
namespace {

using hybridtrack::detection::testing::random_rotation;
using hybridtrack::detection::testing::random_unit;
using hybridtrack::detection::testing::snapshot_of;
using hybridtrack::detection::testing::binomial_tolerance;

Eigen::Quaterniond axis_angle_deg(double deg, const Eigen::Vector3d& axis) {
  return Eigen::Quaterniond(Eigen::AngleAxisd(deg_to_rad(deg), axis.normalized()));
}

/// A three-sensor stylus: sensors 80, 67 and 78 mm apart, optionally with known orientations.
RigidBody shape_stylus(bool with_orientation = false) {
  RigidBody body;
  body.name = "Stylus";
  body.sensors = {"s0", "s1", "s2"};
  body.p_sensor_in_body_mm = {Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(80, 0, 0), Eigen::Vector3d(30, 60, 0)};
  if (with_orientation) {
    body.q_body_sensor = {Eigen::Quaterniond::Identity(), axis_angle_deg(90.0, Eigen::Vector3d::UnitX()),
                          axis_angle_deg(40.0, Eigen::Vector3d(1, 2, 3))};
  }
  return body;
}

/// A four-sensor body, no three of its sensors collinear.
RigidBody four_sensor_body() {
  RigidBody body;
  body.name = "Quad";
  body.sensors = {"a", "b", "c", "d"};
  body.p_sensor_in_body_mm = {Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(90, 0, 0), Eigen::Vector3d(20, 70, 0),
                              Eigen::Vector3d(60, 40, 30)};
  return body;
}

Eigen::Vector3d centroid_of(const RigidBody& body) {
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  for (const auto& p : body.p_sensor_in_body_mm) c += p;
  return c / static_cast<double>(body.p_sensor_in_body_mm.size());
}

/// Readings of `body` at rotation q with its centroid at `centroid_frame` (mm); with `noise`
/// and `rng`, Gaussian noise exactly as the noise model says at each sensor's range.
std::vector<SensorReading> readings_of(const RigidBody& body, const Eigen::Quaterniond& q,
                                       const Eigen::Vector3d& centroid_frame, const NoiseModel* noise = nullptr,
                                       std::mt19937_64* rng = nullptr) {
  std::normal_distribution<double> gauss(0.0, 1.0);
  const Eigen::Vector3d c = centroid_of(body);
  std::vector<SensorReading> out;
  for (std::size_t i = 0; i < body.p_sensor_in_body_mm.size(); ++i) {
    SensorReading s;
    s.valid = true;
    s.p_mm = q * (body.p_sensor_in_body_mm[i] - c) + centroid_frame;
    s.range_mm = s.p_mm.norm();
    if (!body.q_body_sensor.empty()) {
      s.has_orientation = true;
      s.q = q * body.q_body_sensor[i];
    }
    if (noise != nullptr && rng != nullptr) {
      s.p_mm += noise->sigma_mm(s.range_mm) * Eigen::Vector3d(gauss(*rng), gauss(*rng), gauss(*rng));
      if (s.has_orientation) {
        const Eigen::Vector3d n = deg_to_rad(noise->orientation_sigma_deg(s.range_mm)) *
                                  Eigen::Vector3d(gauss(*rng), gauss(*rng), gauss(*rng));
        s.q = s.q * Eigen::Quaterniond(Eigen::AngleAxisd(n.norm(), n.normalized()));
      }
    }
    out.push_back(s);
  }
  return out;
}

double sidak(double alpha, int m) {
  return 1.0 - std::pow(1.0 - alpha, 1.0 / m);
}

std::unique_ptr<ShapeDetector> make_shape(const RigidBody& body, const ShapeOptions& options = {}) {
  auto det = ShapeDetector::create(body, options);
  EXPECT_TRUE(det) << det.error().message;
  return det ? std::move(*det) : nullptr;
}

TEST(ShapeDetector, FitMatchesRegisterPoints) {
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> coordinate(-60.0, 60.0);
  std::uniform_real_distribution<double> range(150.0, 450.0);
  const NoiseModel noise;
  for (int trial = 0; trial < 200; ++trial) {
    RigidBody body;
    const std::size_t n = 3 + static_cast<std::size_t>(trial % 5);
    for (std::size_t i = 0; i < n; ++i) {
      body.sensors.push_back("s" + std::to_string(i));
      body.p_sensor_in_body_mm.emplace_back(coordinate(rng), coordinate(rng), coordinate(rng));
    }
    auto det = make_shape(body);
    ASSERT_TRUE(det);
    const auto readings = readings_of(body, random_rotation(rng), range(rng) * random_unit(rng), &noise, &rng);
    const Decision d = det->evaluate(snapshot_of(readings));
    ASSERT_TRUE(d.evaluated);

    std::vector<Eigen::Vector3d> fixed;
    std::vector<double> weights;
    for (const auto& r : readings) {
      fixed.push_back(r.p_mm);
      weights.push_back(1.0 / std::pow(noise.sigma_mm(r.range_mm), 2));
    }
    registration::RegistrationOptions reg_options;
    reg_options.weights = weights;
    auto reg = registration::register_points(body.p_sensor_in_body_mm, fixed, reg_options);
    ASSERT_TRUE(reg) << reg.error().message;
    EXPECT_LT(rotation_distance_rad(det->last_fit(), reg->T_fixed_moving), 1e-9);
    EXPECT_LT(translation_distance_mm(det->last_fit(), reg->T_fixed_moving), 1e-9);
    EXPECT_NEAR(d.statistic, reg->fre_rms_mm, 1e-9);
    double chi2 = 0.0;
    for (std::size_t i = 0; i < n; ++i) {
      EXPECT_NEAR(det->residuals_mm()[i], reg->residuals_mm[i], 1e-9);
      chi2 += weights[i] * reg->residuals_mm[i] * reg->residuals_mm[i];
    }
    EXPECT_NEAR(det->last_position_chi2(), chi2, 1e-6 * (1.0 + chi2));
  }
}

TEST(ShapeDetector, RigidReadingsDoNotFire) {
  auto det = make_shape(shape_stylus(true));
  ASSERT_TRUE(det);
  EXPECT_EQ(det->name(), "shape");
  EXPECT_EQ(det->unit(), "mm");
  std::mt19937_64 rng(4);
  for (int trial = 0; trial < 100; ++trial) {
    const Eigen::Quaterniond q = random_rotation(rng);
    const Eigen::Vector3d centre = 305.0 * random_unit(rng);
    const auto readings = readings_of(shape_stylus(true), q, centre);
    const Decision d = det->evaluate(snapshot_of(readings));
    ASSERT_TRUE(d.evaluated);
    EXPECT_LT(d.statistic, 1e-9);
    EXPECT_FALSE(d.distorted);
    EXPECT_EQ(det->last_alarm(), ShapeAlarm::None);
    EXPECT_LT(det->last_orientation_deg(), 1e-5);
    EXPECT_LT(rotation_distance_rad(det->last_fit(), *Pose::from_quaternion(q, Eigen::Vector3d::Zero())), 1e-9);
    // Deterministic: the same snapshot gives the same answer.
    const Decision again = det->evaluate(snapshot_of(readings));
    EXPECT_EQ(again.statistic, d.statistic);
    EXPECT_EQ(again.threshold, d.threshold);
  }
}

TEST(ShapeDetector, StylusCatchesASidewaysShiftThatPairDistanceMisses) {
  // Sensor 1 moves 3 mm on the sphere around sensor 0, within the stylus plane: the
  // distance 0-1 stays 80 mm, the distance 1-2 changes.
  const RigidBody body = shape_stylus();
  const double angle = 2.0 * std::asin(1.5 / 80.0);
  std::mt19937_64 rng(5);
  PairDistanceOptions pair_options;  // pair (0, 1)
  auto pair = PairDistanceDetector::create(body, pair_options);
  ASSERT_TRUE(pair) << pair.error().message;
  auto shape = make_shape(body);
  ASSERT_TRUE(shape);
  for (int trial = 0; trial < 50; ++trial) {
    const Eigen::Quaterniond q = random_rotation(rng);
    auto readings = readings_of(body, q, 305.0 * random_unit(rng));
    const Eigen::Vector3d normal = q * Eigen::Vector3d::UnitZ();
    const Eigen::Vector3d before = readings[1].p_mm;
    readings[1].p_mm = readings[0].p_mm + Eigen::AngleAxisd(angle, normal) * (before - readings[0].p_mm);
    ASSERT_NEAR((readings[1].p_mm - before).norm(), 3.0, 1e-9);

    const Decision by_pair = (*pair)->evaluate(snapshot_of(readings));
    ASSERT_TRUE(by_pair.evaluated);
    EXPECT_LT(by_pair.statistic, 1e-9);
    EXPECT_FALSE(by_pair.distorted);

    const Decision by_shape = shape->evaluate(snapshot_of(readings));
    ASSERT_TRUE(by_shape.evaluated);
    EXPECT_TRUE(by_shape.distorted) << "rms " << by_shape.statistic << " threshold " << by_shape.threshold;
    EXPECT_EQ(shape->last_alarm(), ShapeAlarm::Position);
    if (trial == 0) {
      std::printf("[ measured ] 3 mm sideways shift: RMS %.3f mm, threshold %.3f mm\n", by_shape.statistic,
                  by_shape.threshold);
    }
  }

  // With noise as the model says, the shift is found nearly always at 250 mm.
  const NoiseModel noise;
  int found = 0;
  constexpr int kTrials = 2000;
  for (int trial = 0; trial < kTrials; ++trial) {
    const Eigen::Quaterniond q = random_rotation(rng);
    auto readings = readings_of(body, q, 250.0 * random_unit(rng), &noise, &rng);
    const Eigen::Vector3d p0 = readings[0].p_mm;
    readings[1].p_mm = p0 + Eigen::AngleAxisd(angle, q * Eigen::Vector3d::UnitZ()) * (readings[1].p_mm - p0);
    if (shape->evaluate(snapshot_of(readings)).distorted) ++found;
  }
  std::printf("[ measured ] 3 mm sideways shift at 250 mm with noise: detected %.4f\n",
              static_cast<double>(found) / kTrials);
  EXPECT_GT(found, 0.95 * kTrials);
}

TEST(ShapeDetector, PositionThresholdIsTheChiSquareQuantile) {
  const NoiseModel noise;
  const double sigma = noise.sigma_mm(305.0);
  {
    auto det = make_shape(shape_stylus());
    ASSERT_TRUE(det);
    auto readings = readings_of(shape_stylus(), Eigen::Quaterniond::Identity(), Eigen::Vector3d(0, 0, 305));
    for (auto& r : readings) r.range_mm = 305.0;
    readings[2].p_mm.x() += 0.3;
    const Decision d = det->evaluate(snapshot_of(readings));
    ASSERT_TRUE(d.evaluated);
    // 3 sensors: 3 * 3 - 6 = 3 degrees of freedom, chi2_0.99(3) = 11.34.
    EXPECT_NEAR(d.threshold, std::sqrt(11.344866730144373 * sigma * sigma / 3.0), 1e-9);
    readings[2].p_mm.x() -= 0.3;  // residuals all 0: the same value by the mean-sigma formula
    EXPECT_NEAR(det->evaluate(snapshot_of(readings)).threshold, std::sqrt(11.344866730144373 * sigma * sigma / 3.0),
                1e-12);
  }
  {
    auto det = make_shape(four_sensor_body());
    ASSERT_TRUE(det);
    auto readings = readings_of(four_sensor_body(), Eigen::Quaterniond::Identity(), Eigen::Vector3d(0, 0, 305));
    for (auto& r : readings) r.range_mm = 305.0;
    readings[1].p_mm.y() += 0.5;
    const Decision d4 = det->evaluate(snapshot_of(readings));
    ASSERT_TRUE(d4.evaluated);
    EXPECT_NEAR(d4.threshold, std::sqrt(chi_square_upper_quantile(6.0, 0.01) * sigma * sigma / 4.0), 1e-9);
    readings[3].valid = false;  // 3 valid sensors left: 3 degrees of freedom
    const Decision d3 = det->evaluate(snapshot_of(readings));
    ASSERT_TRUE(d3.evaluated);
    EXPECT_NEAR(d3.threshold, std::sqrt(chi_square_upper_quantile(3.0, 0.01) * sigma * sigma / 3.0), 1e-9);
    EXPECT_TRUE(std::isnan(det->residuals_mm()[3]));
  }
  {
    // Unequal sigmas: statistic > threshold exactly when T > chi2 quantile.
    auto det = make_shape(four_sensor_body());
    ASSERT_TRUE(det);
    const double q6 = chi_square_upper_quantile(6.0, 0.01);
    std::mt19937_64 rng(6);
    int fired = 0;
    for (int trial = 0; trial < 2000; ++trial) {
      auto readings = readings_of(four_sensor_body(), random_rotation(rng), 330.0 * random_unit(rng), &noise, &rng);
      readings[trial % 4].p_mm += 1.0 * random_unit(rng);
      const Decision d = det->evaluate(snapshot_of(readings));
      ASSERT_TRUE(d.evaluated);
      EXPECT_EQ(d.distorted, det->last_position_chi2() > q6);
      EXPECT_EQ(d.distorted, d.statistic > d.threshold);
      if (d.distorted) ++fired;
    }
    EXPECT_GT(fired, 100);  // both branches were exercised
    EXPECT_LT(fired, 1900);
  }
}

TEST(ShapeDetector, FixedThresholdOnTheRmsResidual) {
  ShapeOptions options;
  options.threshold.fixed = 1.0;
  auto det = make_shape(shape_stylus(), options);
  ASSERT_TRUE(det);
  // Stretch the stylus about its centroid by 1 + e: by symmetry the fit is the identity and
  // the residuals are e |p_i - c|, so RMS = e sqrt(mean |p_i - c|^2).
  const RigidBody body = shape_stylus();
  const Eigen::Vector3d c = centroid_of(body);
  double mean_sq = 0.0;
  for (const auto& p : body.p_sensor_in_body_mm) mean_sq += (p - c).squaredNorm() / 3.0;
  for (const double rms : {0.9, 1.1}) {
    const double e = rms / std::sqrt(mean_sq);
    std::vector<SensorReading> readings(3);
    for (std::size_t i = 0; i < 3; ++i) {
      readings[i].valid = true;
      readings[i].p_mm = Eigen::Vector3d(0, 0, 300) + (1.0 + e) * (body.p_sensor_in_body_mm[i] - c);
      readings[i].range_mm = 305.0;  // equal weights: the symmetric fit
    }
    const Decision d = det->evaluate(snapshot_of(readings));
    ASSERT_TRUE(d.evaluated);
    EXPECT_NEAR(d.statistic, rms, 1e-9);
    EXPECT_DOUBLE_EQ(d.threshold, 1.0);
    EXPECT_EQ(d.distorted, rms > 1.0);
    EXPECT_EQ(det->last_alarm(), rms > 1.0 ? ShapeAlarm::Position : ShapeAlarm::None);
  }
}

TEST(ShapeDetector, OrientationPartFixedMode) {
  ShapeOptions options;
  options.threshold.fixed = 1.0;  // orientation_fixed_deg keeps its default, 2 deg
  auto det = make_shape(shape_stylus(true), options);
  ASSERT_TRUE(det);
  std::mt19937_64 rng(7);
  for (const double tilt : {1.5, 2.5}) {
    const Eigen::Quaterniond q = random_rotation(rng);
    auto readings = readings_of(shape_stylus(true), q, 305.0 * random_unit(rng));
    readings[2].q = axis_angle_deg(tilt, random_unit(rng)) * readings[2].q;
    const Decision d = det->evaluate(snapshot_of(readings));
    ASSERT_TRUE(d.evaluated);
    EXPECT_LT(d.statistic, 1e-9);
    EXPECT_NEAR(det->last_orientation_deg(), tilt, 1e-6);
    EXPECT_NEAR(det->orientation_angles_deg()[2], tilt, 1e-6);
    EXPECT_LT(det->orientation_angles_deg()[0], 1e-6);
    EXPECT_DOUBLE_EQ(det->orientation_thresholds_deg()[2], 2.0);
    EXPECT_EQ(d.distorted, tilt > 2.0);
    EXPECT_EQ(det->last_alarm(), tilt > 2.0 ? ShapeAlarm::Orientation : ShapeAlarm::None);

    // Stretched by 5 % about the centroid with equal weights: the fitted rotation stays
    // exact (so do the angles) and the RMS residual is 5 % of the sensors' RMS spread.
    const Eigen::Vector3d c = (readings[0].p_mm + readings[1].p_mm + readings[2].p_mm) / 3.0;
    for (auto& r : readings) {
      r.p_mm = c + 1.05 * (r.p_mm - c);
      r.range_mm = 305.0;
    }
    const Decision both = det->evaluate(snapshot_of(readings));
    EXPECT_TRUE(both.distorted);
    EXPECT_GT(both.statistic, 1.0);
    EXPECT_NEAR(det->last_orientation_deg(), tilt, 1e-6);
    EXPECT_EQ(det->last_alarm(), tilt > 2.0 ? ShapeAlarm::Both : ShapeAlarm::Position);
  }
}

TEST(ShapeDetector, OrientationPartNoiseMode) {
  const NoiseModel noise;
  auto det = make_shape(shape_stylus(true));
  ASSERT_TRUE(det);
  auto readings = readings_of(shape_stylus(true), Eigen::Quaterniond::Identity(), Eigen::Vector3d(0, 0, 305));
  readings[1].q = axis_angle_deg(3.0, Eigen::Vector3d(0, 1, 1)) * readings[1].q;
  const Decision d = det->evaluate(snapshot_of(readings));
  ASSERT_TRUE(d.evaluated);
  EXPECT_TRUE(d.distorted);
  EXPECT_EQ(det->last_alarm(), ShapeAlarm::Orientation);
  EXPECT_NEAR(det->last_orientation_deg(), 3.0, 1e-6);
  EXPECT_LT(d.statistic, d.threshold);
  for (std::size_t i = 0; i < 3; ++i) {
    // The fit's rotation uncertainty widens the reading's own s * sqrt(q) = 0.1 * 3.95 deg.
    EXPECT_GT(det->orientation_thresholds_deg()[i], 0.1 * std::sqrt(chi_square_upper_quantile(3.0, sidak(0.01, 4))));
    EXPECT_LT(det->orientation_thresholds_deg()[i], 2.0);
  }

  // A body a hundred times larger pins the rotation down: the threshold becomes the
  // reading's own, s(r) sqrt(chi2_{1-alpha'}(3)) with alpha' the Sidak share of 4 tests.
  RigidBody large = shape_stylus(true);
  for (auto& p : large.p_sensor_in_body_mm) p *= 100.0;
  auto det_large = make_shape(large);
  ASSERT_TRUE(det_large);
  std::mt19937_64 rng(8);
  for (const double range : {200.0, 305.0, 400.0}) {
    auto r = readings_of(large, random_rotation(rng), Eigen::Vector3d(0, 0, 5000));
    for (auto& s : r) s.range_mm = range;
    r[0].q = axis_angle_deg(0.5, random_unit(rng)) * r[0].q;
    ASSERT_TRUE(det_large->evaluate(snapshot_of(r)).evaluated);
    const double expected =
        noise.orientation_sigma_deg(range) * std::sqrt(chi_square_upper_quantile(3.0, sidak(0.01, 4)));
    for (std::size_t i = 0; i < 3; ++i) {
      EXPECT_NEAR(det_large->orientation_thresholds_deg()[i], expected, 0.01 * expected) << "range " << range;
    }
  }

  // With 2 of the 3 sensors reporting an orientation, m = 3 tests.
  auto r = readings_of(large, Eigen::Quaterniond::Identity(), Eigen::Vector3d(0, 0, 5000));
  for (auto& s : r) s.range_mm = 305.0;
  r[1].has_orientation = false;
  ASSERT_TRUE(det_large->evaluate(snapshot_of(r)).evaluated);
  EXPECT_TRUE(std::isnan(det_large->orientation_angles_deg()[1]));
  const double expected3 = 0.1 * std::sqrt(chi_square_upper_quantile(3.0, sidak(0.01, 3)));
  EXPECT_NEAR(det_large->orientation_thresholds_deg()[0], expected3, 0.01 * expected3);
}

TEST(ShapeDetector, MissingInputsAreNotEvaluated) {
  auto det = make_shape(shape_stylus(true));
  ASSERT_TRUE(det);
  auto readings = readings_of(shape_stylus(true), Eigen::Quaterniond::Identity(), Eigen::Vector3d(0, 0, 305));
  readings[2].p_mm.x() += 20.0;  // grossly distorted: only missing data may silence it
  ASSERT_TRUE(det->evaluate(snapshot_of(readings)).distorted);

  for (std::size_t which = 0; which < 3; ++which) {
    auto r = readings;
    r[which].valid = false;
    const Decision d = det->evaluate(snapshot_of(r));
    EXPECT_FALSE(d.evaluated);
    EXPECT_FALSE(d.distorted);
    EXPECT_TRUE(std::isnan(d.statistic));
    EXPECT_EQ(det->last_alarm(), ShapeAlarm::None);
    EXPECT_TRUE(std::isnan(det->last_orientation_deg()));
    EXPECT_TRUE(std::isnan(det->last_position_chi2()));
    for (const double res : det->residuals_mm()) EXPECT_TRUE(std::isnan(res));
  }
  auto nan_position = readings;
  nan_position[1].p_mm.z() = kNaN;
  EXPECT_FALSE(det->evaluate(snapshot_of(nan_position)).evaluated);
  auto too_few = readings;
  too_few.pop_back();
  EXPECT_FALSE(det->evaluate(snapshot_of(too_few)).evaluated);
  EXPECT_FALSE(det->evaluate(BodySnapshot{}).evaluated);

  // Orientation missing from the readings, from the body, or switched off: position only.
  auto no_orientation = readings;
  for (auto& r : no_orientation) r.has_orientation = false;
  ASSERT_TRUE(det->evaluate(snapshot_of(no_orientation)).evaluated);
  EXPECT_TRUE(std::isnan(det->last_orientation_deg()));
  auto tilted = readings_of(shape_stylus(true), Eigen::Quaterniond::Identity(), Eigen::Vector3d(0, 0, 305));
  tilted[0].q = axis_angle_deg(10.0, Eigen::Vector3d::UnitX()) * tilted[0].q;
  ASSERT_TRUE(det->evaluate(snapshot_of(tilted)).distorted);
  auto nan_q = tilted;
  nan_q[0].q.w() = kNaN;
  const Decision skipped = det->evaluate(snapshot_of(nan_q));
  EXPECT_TRUE(skipped.evaluated);
  EXPECT_FALSE(skipped.distorted);
  EXPECT_TRUE(std::isnan(det->orientation_angles_deg()[0]));
  auto det_no_q = make_shape(shape_stylus(false));
  ASSERT_TRUE(det_no_q);
  EXPECT_FALSE(det_no_q->evaluate(snapshot_of(tilted)).distorted);
  EXPECT_TRUE(std::isnan(det_no_q->last_orientation_deg()));
  ShapeOptions off;
  off.use_orientation = false;
  auto det_off = make_shape(shape_stylus(true), off);
  ASSERT_TRUE(det_off);
  EXPECT_FALSE(det_off->evaluate(snapshot_of(tilted)).distorted);
  EXPECT_TRUE(std::isnan(det_off->last_orientation_deg()));

  // Four sensors, three of them on a line: losing the fourth leaves the roll undetermined.
  RigidBody line = four_sensor_body();
  line.p_sensor_in_body_mm = {Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(50, 0, 0), Eigen::Vector3d(100, 0, 0),
                              Eigen::Vector3d(30, 60, 0)};
  auto det_line = make_shape(line);
  ASSERT_TRUE(det_line);
  auto r = readings_of(line, Eigen::Quaterniond::Identity(), Eigen::Vector3d(0, 0, 305));
  EXPECT_TRUE(det_line->evaluate(snapshot_of(r)).evaluated);
  r[3].valid = false;
  EXPECT_FALSE(det_line->evaluate(snapshot_of(r)).evaluated);
}

TEST(ShapeDetector, RejectsInvalidOptions) {
  const auto message_of = [](const RigidBody& body, const ShapeOptions& options) -> std::string {
    auto det = ShapeDetector::create(body, options);
    return det ? std::string("<created>") : det.error().message;
  };
  const auto contains = [](const std::string& s, const std::string& part) { return s.find(part) != std::string::npos; };
  EXPECT_EQ(message_of(shape_stylus(true), {}), "<created>");

  RigidBody two = shape_stylus();
  two.sensors.pop_back();
  two.p_sensor_in_body_mm.pop_back();
  EXPECT_TRUE(contains(message_of(two, {}), "has 2 sensors; the shape check needs at least 3")) << message_of(two, {});
  RigidBody mismatch = shape_stylus();
  mismatch.p_sensor_in_body_mm.pop_back();
  EXPECT_TRUE(contains(message_of(mismatch, {}), "2 sensor positions for 3 sensors")) << message_of(mismatch, {});
  RigidBody nan_position = shape_stylus();
  nan_position.p_sensor_in_body_mm[1].x() = kNaN;
  EXPECT_TRUE(contains(message_of(nan_position, {}), "sensor 1 has a NaN")) << message_of(nan_position, {});
  RigidBody collinear = shape_stylus();
  collinear.p_sensor_in_body_mm[2] = Eigen::Vector3d(40, 0, 0);
  EXPECT_TRUE(contains(message_of(collinear, {}), "collinear")) << message_of(collinear, {});
  auto collinear_error = ShapeDetector::create(collinear);
  ASSERT_FALSE(collinear_error);
  EXPECT_EQ(collinear_error.error().code, ErrorCode::Degenerate);
  RigidBody q_mismatch = shape_stylus(true);
  q_mismatch.q_body_sensor.pop_back();
  EXPECT_TRUE(contains(message_of(q_mismatch, {}), "2 sensor orientations for 3 sensors"));
  RigidBody q_bad = shape_stylus(true);
  q_bad.q_body_sensor[1].coeffs() *= 2.0;
  EXPECT_TRUE(contains(message_of(q_bad, {}), "orientation of sensor 1")) << message_of(q_bad, {});

  ShapeOptions o;
  o.threshold.fixed = -0.5;
  EXPECT_TRUE(contains(message_of(shape_stylus(), o), "threshold.fixed -0.5")) << message_of(shape_stylus(), o);
  for (const double alpha : {0.0, 1.0, 1.5, kNaN}) {
    o = {};
    o.threshold.false_alarm_rate = alpha;
    EXPECT_TRUE(contains(message_of(shape_stylus(), o), "is outside (0, 1)")) << alpha;
  }
  o = {};
  o.threshold.false_alarm_rate = 1.5;
  EXPECT_TRUE(contains(message_of(shape_stylus(), o), "false_alarm_rate 1.5 is outside (0, 1)"));
  for (const double deg : {0.0, -2.0, kNaN}) {
    o = {};
    o.orientation_fixed_deg = deg;
    EXPECT_TRUE(contains(message_of(shape_stylus(), o), "orientation_fixed_deg")) << deg;
  }
  o = {};
  o.noise.sigma_ref_mm = 0.0;
  EXPECT_TRUE(contains(message_of(shape_stylus(), o), "noise.sigma_ref_mm 0")) << message_of(shape_stylus(), o);
  o = {};
  o.noise.orientation_sigma_ref_deg = -0.1;
  EXPECT_TRUE(contains(message_of(shape_stylus(), o), "noise.orientation_sigma_ref_deg -0.1"))
      << message_of(shape_stylus(), o);
  o = {};
  o.noise.sigma_floor_mm = kNaN;
  EXPECT_TRUE(contains(message_of(shape_stylus(), o), "noise.sigma_floor_mm")) << message_of(shape_stylus(), o);
  o = {};
  o.noise.orientation_exponent = std::numeric_limits<double>::infinity();
  EXPECT_TRUE(contains(message_of(shape_stylus(), o), "noise.orientation_exponent")) << message_of(shape_stylus(), o);
}

struct RateCounts {
  int samples = 0;
  int fired = 0;
  int position = 0;              ///< position part fired
  std::vector<int> orientation;  ///< per sensor: its orientation test fired
  std::vector<int> naive;        ///< per sensor: angle > s sqrt(q), ignoring the fit's rotation error
};

RateCounts run_distortion_free(ShapeDetector& det, const RigidBody& body, const NoiseModel& noise, double range_mm,
                               int samples, std::uint64_t seed, double dropout = 0.0, double naive_q = 0.0) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  RateCounts counts;
  counts.samples = samples;
  counts.orientation.assign(body.sensors.size(), 0);
  counts.naive.assign(body.sensors.size(), 0);
  for (int s = 0; s < samples; ++s) {
    auto readings = readings_of(body, random_rotation(rng), range_mm * random_unit(rng), &noise, &rng);
    if (dropout > 0.0 && u(rng) < dropout) readings[static_cast<std::size_t>(s) % readings.size()].valid = false;
    const Decision d = det.evaluate(snapshot_of(readings));
    EXPECT_TRUE(d.evaluated);
    if (d.distorted) ++counts.fired;
    if (det.last_alarm() == ShapeAlarm::Position || det.last_alarm() == ShapeAlarm::Both) ++counts.position;
    for (std::size_t i = 0; i < body.sensors.size(); ++i) {
      const double angle = det.orientation_angles_deg()[i];
      if (angle > det.orientation_thresholds_deg()[i]) ++counts.orientation[i];
      if (angle > noise.orientation_sigma_deg(readings[i].range_mm) * std::sqrt(naive_q)) ++counts.naive[i];
    }
  }
  return counts;
}

double rate(int count, int samples) {
  return static_cast<double>(count) / static_cast<double>(samples);
}

TEST(ShapeDetector, DistortionFreeReadingsFireAtTheConfiguredRatePositionOnly) {
  constexpr int kSamples = 20000;
  constexpr double kAlpha = 0.01;
  const NoiseModel noise;
  auto det = make_shape(shape_stylus());
  ASSERT_TRUE(det);
  std::uint64_t seed = 200;
  for (const double range : {150.0, 305.0, 450.0}) {
    const RateCounts c = run_distortion_free(*det, shape_stylus(), noise, range, kSamples, ++seed);
    std::printf("[ measured ] shape, 3-sensor stylus, range %.0f mm: false-alarm rate %.4f\n", range,
                rate(c.fired, kSamples));
    EXPECT_NEAR(rate(c.fired, kSamples), kAlpha, binomial_tolerance(kAlpha, kSamples)) << "range " << range;
  }
  // Four sensors, one of them dropping out 30 % of the time (3n - 6 = 6 or 3 degrees of freedom).
  auto det4 = make_shape(four_sensor_body());
  ASSERT_TRUE(det4);
  const RateCounts c4 = run_distortion_free(*det4, four_sensor_body(), noise, 305.0, kSamples, ++seed, 0.3);
  std::printf("[ measured ] shape, 4-sensor body with dropouts, range 305 mm: false-alarm rate %.4f\n",
              rate(c4.fired, kSamples));
  EXPECT_NEAR(rate(c4.fired, kSamples), kAlpha, binomial_tolerance(kAlpha, kSamples));
}

TEST(ShapeDetector, DistortionFreeReadingsWithOrientationKeepTheRate) {
  constexpr int kSamples = 20000;
  constexpr double kAlpha = 0.01;
  const double share = sidak(kAlpha, 4);  // the position test and three orientation tests
  const double naive_q = chi_square_upper_quantile(3.0, share);
  std::uint64_t seed = 300;
  {
    // Small stylus: the fit's rotation error dominates the reading's 0.1 deg. Each part
    // fires at its Sidak share; the orientation tests share the fit's error, so the whole
    // test fires at most at alpha.
    const NoiseModel noise;
    auto det = make_shape(shape_stylus(true));
    ASSERT_TRUE(det);
    for (const double range : {200.0, 305.0, 400.0}) {
      const RateCounts c = run_distortion_free(*det, shape_stylus(true), noise, range, kSamples, ++seed, 0.0, naive_q);
      std::printf(
          "[ measured ] shape+orientation, stylus, range %.0f mm: rate %.4f (position %.4f, orientation %.4f %.4f "
          "%.4f, share %.4f; ignoring the fit's rotation error %.4f)\n",
          range, rate(c.fired, kSamples), rate(c.position, kSamples), rate(c.orientation[0], kSamples),
          rate(c.orientation[1], kSamples), rate(c.orientation[2], kSamples), share, rate(c.naive[0], kSamples));
      const double share_tol = binomial_tolerance(share, kSamples);
      EXPECT_NEAR(rate(c.position, kSamples), share, share_tol);
      for (std::size_t i = 0; i < 3; ++i) EXPECT_NEAR(rate(c.orientation[i], kSamples), share, share_tol) << i;
      EXPECT_LE(rate(c.fired, kSamples), kAlpha + binomial_tolerance(kAlpha, kSamples));
      EXPECT_GT(rate(c.fired, kSamples), 2.0 * share);
      // The reading's own sigma alone would fire far too often.
      EXPECT_GT(rate(c.naive[0], kSamples), 5.0 * share);
    }
  }
  {
    // Orientation noise well above the fit's rotation error: the tests are nearly
    // independent and the whole test fires at alpha.
    NoiseModel noise;
    noise.orientation_sigma_ref_deg = 2.0;
    ShapeOptions options;
    options.noise = noise;
    auto det = make_shape(shape_stylus(true), options);
    ASSERT_TRUE(det);
    const RateCounts c = run_distortion_free(*det, shape_stylus(true), noise, 305.0, kSamples, ++seed);
    std::printf("[ measured ] shape+orientation, orientation-noise dominated, range 305 mm: rate %.4f\n",
                rate(c.fired, kSamples));
    EXPECT_NEAR(rate(c.fired, kSamples), kAlpha, binomial_tolerance(kAlpha, kSamples));
  }
}

TEST(ShapeDetector, EvaluateDoesNotAllocate) {
  auto det = make_shape(four_sensor_body());
  ASSERT_TRUE(det);
  auto det_q = make_shape(shape_stylus(true));
  ASSERT_TRUE(det_q);
  auto readings = readings_of(four_sensor_body(), Eigen::Quaterniond::Identity(), Eigen::Vector3d(0, 0, 305));
  readings[0].p_mm.x() += 3.0;
  auto readings_q = readings_of(shape_stylus(true), Eigen::Quaterniond::Identity(), Eigen::Vector3d(0, 0, 305));
  readings_q[1].q = axis_angle_deg(3.0, Eigen::Vector3d::UnitY()) * readings_q[1].q;
  const BodySnapshot snap = snapshot_of(readings);
  const BodySnapshot snap_q = snapshot_of(readings_q);
  {
    const long before = hybridtrack::testing::allocations.load();
    int* volatile probe = new int(1);
    delete probe;
    ASSERT_GT(hybridtrack::testing::allocations.load(), before) << "the allocation probe does not count";
  }
  const long before = hybridtrack::testing::allocations.load();
  int fired = 0;
  for (int i = 0; i < 100; ++i) {
    fired += det->evaluate(snap).distorted ? 1 : 0;
    fired += det_q->evaluate(snap_q).distorted ? 1 : 0;
  }
  EXPECT_EQ(hybridtrack::testing::allocations.load(), before);
  EXPECT_EQ(fired, 200);
}

}  // namespace
}  // namespace hybridtrack::detection
