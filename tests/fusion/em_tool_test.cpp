// EmToolMeasurer: tool poses from known sensor layouts (fit and single sensor), statuses,
// the noise formulas, and the shape detector's verdict on a displaced sensor.
#include "fusion_test_support.hpp"
#include "hybridtrack/fusion/em_tool.hpp"

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <vector>

namespace hybridtrack::fusion {
namespace {

using testing::axis_angle;
using testing::expect_pose_near;
using testing::kLayout;

using testing::make_pose;

detection::RigidBody three_sensor_body(bool with_orientations = true) {
  detection::RigidBody b;
  b.name = "Stylus";
  b.sensors = {"s1", "s2", "s3"};
  b.p_sensor_in_body_mm = kLayout;
  if (with_orientations) b.q_body_sensor.assign(3, Eigen::Quaterniond::Identity());
  return b;
}

// The emitter is at the reference origin: a sensor's range is |p|.
const Pose kTrue = make_pose(axis_angle(0.7, Eigen::Vector3d(1.0, -2.0, 0.5)), Eigen::Vector3d(40.0, -20.0, -300.0));

/// Noise-free readings of `body` at T_ref_tool, status Ok.
std::vector<EmSensorInput> readings(const detection::RigidBody& body, const Pose& T_ref_tool) {
  std::vector<EmSensorInput> in(body.sensors.size());
  for (std::size_t i = 0; i < in.size(); ++i) {
    const Eigen::Quaterniond q_body_sensor =
        body.q_body_sensor.empty() ? Eigen::Quaterniond::Identity() : body.q_body_sensor[i];
    const Pose T_ref_sensor = T_ref_tool * make_pose(q_body_sensor, body.p_sensor_in_body_mm[i]);
    in[i].status = TrackingStatus::Ok;
    in[i].reading.valid = true;
    in[i].reading.p_mm = T_ref_sensor.translation();
    in[i].reading.has_orientation = true;
    in[i].reading.q = T_ref_sensor.rotation();
    in[i].reading.range_mm = T_ref_sensor.translation().norm();
  }
  return in;
}

EmToolMeasurer measurer(const detection::RigidBody& body, const detection::DetectorSetOptions& d = {}) {
  auto m = EmToolMeasurer::create(body, d);
  EXPECT_TRUE(m) << m.error().message;
  return std::move(*m);
}

TEST(EmToolMeasurer, ThreeSensorsGiveTheToolPoseBack) {
  const detection::RigidBody body = three_sensor_body();
  EmToolMeasurer m = measurer(body);
  EXPECT_EQ(m.sensor_count(), 3u);
  EXPECT_EQ(m.detectors(), nullptr);
  const auto in = readings(body, kTrue);
  const EmToolMeasurement out = m.measure(2.5, in);
  EXPECT_EQ(out.status, TrackingStatus::Ok);
  EXPECT_TRUE(out.has_pose());
  EXPECT_EQ(out.t_s, 2.5);
  EXPECT_EQ(out.sensors, 3u);
  EXPECT_EQ(out.reasons, 0u);
  expect_pose_near(out.T_ref_tool, kTrue, 1e-9, 1e-9);
  EXPECT_TRUE(std::isfinite(out.sigma_mm));
  EXPECT_TRUE(std::isfinite(out.sigma_rad));
}

TEST(EmToolMeasurer, TheFitNoiseFollowsTheDocumentedFormula) {
  // sigma^2 = (1 / sum w)(1 + d^2 / s^2), rotation sigma^2 = 3 / (2 sum w |a|^2), with
  // w = 1 / sigma(range)^2 of the noise model, d the tool origin's distance from the
  // weighted centroid of the layout and s^2 the weighted mean squared spread.
  const detection::RigidBody body = three_sensor_body();
  const detection::DetectorSetOptions d;
  EmToolMeasurer m = measurer(body, d);
  const auto in = readings(body, kTrue);
  double wsum = 0.0;
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  std::array<double, 3> w{};
  for (std::size_t i = 0; i < 3; ++i) {
    const double s = d.noise.sigma_mm(in[i].reading.range_mm);
    w[i] = 1.0 / (s * s);
    wsum += w[i];
    c += w[i] * kLayout[i];
  }
  c /= wsum;
  double spread = 0.0;
  for (std::size_t i = 0; i < 3; ++i) spread += w[i] * (kLayout[i] - c).squaredNorm();
  const double expected_mm = std::sqrt((1.0 / wsum) * (1.0 + c.squaredNorm() / (spread / wsum)));
  const double expected_rad = std::sqrt(3.0 / (2.0 * spread));
  const EmToolMeasurement out = m.measure(0.0, in);
  EXPECT_NEAR(out.sigma_mm, expected_mm, 1e-12);
  EXPECT_NEAR(out.sigma_rad, expected_rad, 1e-12);
}

TEST(EmToolMeasurer, TheNoiseShrinksWithTheNoiseModel) {
  const detection::RigidBody body = three_sensor_body();
  detection::DetectorSetOptions d;
  EmToolMeasurer a = measurer(body, d);
  d.noise.sigma_ref_mm /= 2.0;
  EmToolMeasurer b = measurer(body, d);
  const auto in = readings(body, kTrue);
  const EmToolMeasurement ma = a.measure(0.0, in), mb = b.measure(0.0, in);
  ASSERT_GT(mb.sigma_mm, d.noise.sigma_floor_mm) << "above the floor, sigma scales with sigma_ref";
  EXPECT_NEAR(mb.sigma_mm / ma.sigma_mm, 0.5, 1e-9);
  EXPECT_NEAR(mb.sigma_rad / ma.sigma_rad, 0.5, 1e-9);
  expect_pose_near(ma.T_ref_tool, mb.T_ref_tool, 1e-9, 1e-9);
}

TEST(EmToolMeasurer, ASensorOutOfVolumeMakesThePoseOutOfVolume) {
  const detection::RigidBody body = three_sensor_body();
  EmToolMeasurer m = measurer(body);
  auto in = readings(body, kTrue);
  in[1].status = TrackingStatus::OutOfVolume;
  const EmToolMeasurement out = m.measure(0.0, in);
  EXPECT_EQ(out.status, TrackingStatus::OutOfVolume);
  EXPECT_TRUE(out.has_pose());
  EXPECT_EQ(out.sensors, 3u);
  expect_pose_near(out.T_ref_tool, kTrue, 1e-9, 1e-9);
}

TEST(EmToolMeasurer, ASingleSensorToolIsTheSensorPoseTimesItsInverseOffset) {
  detection::RigidBody body;
  body.name = "Needle";
  body.sensors = {"tip"};
  body.p_sensor_in_body_mm = {Eigen::Vector3d(10.0, 20.0, 30.0)};
  body.q_body_sensor = {axis_angle(0.4, Eigen::Vector3d(0.0, 1.0, 1.0))};
  const detection::DetectorSetOptions d;
  EmToolMeasurer m = measurer(body, d);
  const Pose T_ref_sensor =
      make_pose(axis_angle(-1.1, Eigen::Vector3d(2.0, 1.0, 0.0)), Eigen::Vector3d(-30.0, 50.0, -250.0));
  std::vector<EmSensorInput> in(1);
  in[0].status = TrackingStatus::Ok;
  in[0].reading.valid = true;
  in[0].reading.p_mm = T_ref_sensor.translation();
  in[0].reading.has_orientation = true;
  in[0].reading.q = T_ref_sensor.rotation();
  in[0].reading.range_mm = 260.0;
  const EmToolMeasurement out = m.measure(0.0, in);
  EXPECT_EQ(out.status, TrackingStatus::Ok);
  EXPECT_EQ(out.sensors, 1u);
  const Pose T_tool_sensor = make_pose(body.q_body_sensor[0], body.p_sensor_in_body_mm[0]);
  const Pose expected = T_ref_sensor * T_tool_sensor.inverse();
  expect_pose_near(out.T_ref_tool, expected, 1e-9, 1e-9);
  // Noise: the reading's position sigma with its orientation sigma times the lever arm.
  const double sp = d.noise.sigma_mm(260.0);
  const double sr = deg_to_rad(d.noise.orientation_sigma_deg(260.0));
  const double lever = body.p_sensor_in_body_mm[0].norm();
  EXPECT_NEAR(out.sigma_mm, std::sqrt(sp * sp + sr * sr * lever * lever), 1e-12);
  EXPECT_NEAR(out.sigma_rad, sr, 1e-15);
  // Without an orientation one sensor gives no pose.
  in[0].reading.has_orientation = false;
  EXPECT_EQ(m.measure(0.0, in).status, TrackingStatus::Invalid);
}

TEST(EmToolMeasurer, WithTwoSensorsTheNearestOneWithAnOrientationGivesThePose) {
  const detection::RigidBody body = three_sensor_body();
  EmToolMeasurer m = measurer(body);
  auto in = readings(body, kTrue);
  in[0].status = TrackingStatus::Missing;
  // Sensor 2 reads a wrong orientation; sensor 1 is made the nearer one.
  in[1].reading.range_mm = 200.0;
  in[2].reading.range_mm = 400.0;
  in[2].reading.q = axis_angle(0.3, Eigen::Vector3d::UnitX()) * in[2].reading.q;
  const EmToolMeasurement out = m.measure(0.0, in);
  EXPECT_EQ(out.status, TrackingStatus::Ok);
  EXPECT_EQ(out.sensors, 2u);
  expect_pose_near(out.T_ref_tool, kTrue, 1e-9, 1e-9);
  // Swap the ranges: now the wrong orientation is used.
  in[1].reading.range_mm = 400.0;
  in[2].reading.range_mm = 200.0;
  EXPECT_GT(rotation_distance_rad(m.measure(0.0, in).T_ref_tool, kTrue), 0.29);
}

TEST(EmToolMeasurer, NoUsableSensorIsMissingAndAWrongCountIsInvalid) {
  const detection::RigidBody body = three_sensor_body();
  EmToolMeasurer m = measurer(body);
  auto in = readings(body, kTrue);
  in[0].status = TrackingStatus::Missing;
  in[1].status = TrackingStatus::Invalid;
  in[2].reading.valid = false;  // status Ok but no position
  const EmToolMeasurement none = m.measure(0.0, in);
  EXPECT_EQ(none.status, TrackingStatus::Missing);
  EXPECT_FALSE(none.has_pose());
  EXPECT_EQ(none.sensors, 0u);
  EXPECT_TRUE(std::isinf(none.sigma_mm));

  const auto full = readings(body, kTrue);
  EXPECT_EQ(m.measure(0.0, std::span<const EmSensorInput>(full.data(), 2)).status, TrackingStatus::Invalid);
  EXPECT_EQ(m.measure(0.0, std::span<const EmSensorInput>()).status, TrackingStatus::Invalid);
}

TEST(EmToolMeasurer, TheShapeDetectorFlagsADisplacedSensor) {
  const detection::RigidBody body = three_sensor_body();
  detection::DetectorSetOptions d;
  d.detectors = 1u << 1;  // "shape"
  ASSERT_EQ(detection::kDetectorNames[1], "shape");
  EmToolMeasurer m = measurer(body, d);
  ASSERT_NE(m.detectors(), nullptr);
  auto in = readings(body, kTrue);
  const EmToolMeasurement clean = m.measure(0.0, in);
  EXPECT_EQ(clean.status, TrackingStatus::Ok);
  EXPECT_EQ(clean.reasons, 0u);
  in[2].reading.p_mm += Eigen::Vector3d(0.0, 20.0, 0.0);
  const EmToolMeasurement bad = m.measure(0.01, in);
  EXPECT_EQ(bad.status, TrackingStatus::Distorted);
  EXPECT_TRUE(bad.has_pose());
  EXPECT_NE(bad.reasons & (1u << 1), 0u);
  EXPECT_EQ(bad.reasons & ~(1u << 1), 0u);
  // An OutOfVolume (uncorrected) reading poses the tool but is not judged (em_input.hpp):
  // two judged sensors are too few for the shape check, and the pose is OutOfVolume, not Ok.
  in[0].status = TrackingStatus::OutOfVolume;
  const EmToolMeasurement outside = m.measure(0.02, in);
  EXPECT_EQ(outside.status, TrackingStatus::OutOfVolume);
  EXPECT_TRUE(outside.has_pose());
  EXPECT_EQ(outside.sensors, 3u);
  EXPECT_EQ(outside.reasons, 0u);
}

TEST(EmToolMeasurer, DetectorsThatDoNotApplyAreLeftOut) {
  // The shape check needs three sensors and the cross-check optical poses: on a one-sensor
  // tool asking for both builds no detector set.
  detection::RigidBody body;
  body.name = "Needle";
  body.sensors = {"tip"};
  body.p_sensor_in_body_mm = {Eigen::Vector3d(0.0, 0.0, 10.0)};
  detection::DetectorSetOptions d;
  d.detectors = (1u << 1) | (1u << 2);
  EmToolMeasurer m = measurer(body, d);
  EXPECT_EQ(m.detectors(), nullptr);
}

TEST(EmToolMeasurer, CreateRefusesInconsistentBodies) {
  detection::RigidBody body = three_sensor_body();
  body.q_body_sensor.pop_back();
  auto m = EmToolMeasurer::create(body, {});
  ASSERT_FALSE(m);
  EXPECT_NE(m.error().message.find("Stylus"), std::string::npos) << m.error().message;
  EXPECT_NE(m.error().message.find("2 sensor orientations for 3 sensors"), std::string::npos) << m.error().message;
  detection::RigidBody empty;
  empty.name = "Empty";
  EXPECT_FALSE(EmToolMeasurer::create(empty, {}));
  detection::DetectorSetOptions bad_noise;
  bad_noise.noise.sigma_ref_mm = 0.0;
  EXPECT_FALSE(EmToolMeasurer::create(three_sensor_body(), bad_noise));
}

}  // namespace
}  // namespace hybridtrack::fusion
