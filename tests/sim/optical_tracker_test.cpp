#include "hybridtrack/sim/optical_tracker.hpp"

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <limits>
#include <numbers>
#include <random>
#include <string>
#include <vector>

namespace hybridtrack::sim {
namespace {

/// Tool +z towards the bar (opt -z), tool x along opt x: the stylus faces the cameras.
const Eigen::Matrix3d kFacing = Eigen::Vector3d(1.0, -1.0, -1.0).asDiagonal();

Pose facing_pose(const Eigen::Vector3d& t_opt_tool) {
  return *Pose::from_rotation(kFacing, t_opt_tool);
}

OpticalTracker default_tracker() {
  return *OpticalTracker::create();
}

OpticalTracker noise_free_tracker() {
  OpticalTrackerConfig config;
  config.angular_sigma_rad = 0.0;
  config.floor_sigma_mm = 0.0;
  return *OpticalTracker::create(config);
}

/// RMS 3-D error of the stylus tip over `trials` measurements at `T_opt_tool` (all Ok).
double tip_rms_mm(const OpticalTracker& tracker, const OpticalTool& tool, const Pose& T_opt_tool, int trials,
                  std::mt19937_64& rng) {
  const Eigen::Vector3d p_tip_true_opt = T_opt_tool * tool.p_tip_in_tool();
  double sum_sq = 0.0;
  for (int k = 0; k < trials; ++k) {
    const OpticalMeasurement m = tracker.measure(tool, T_opt_tool, 0.0, {}, rng);
    EXPECT_EQ(m.sample.status, TrackingStatus::Ok);
    EXPECT_EQ(m.visible_count, tool.led_count());
    const Eigen::Vector3d p_tip_opt = m.sample.pose * tool.p_tip_in_tool();
    sum_sq += (p_tip_opt - p_tip_true_opt).squaredNorm();
  }
  return std::sqrt(sum_sq / trials);
}

TEST(OpticalTrackerConfig, InvalidFieldsAreNamed) {
  OpticalTrackerConfig config;
  config.baseline_mm = 0.0;
  auto r = OpticalTracker::create(config);
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("baseline_mm"), std::string::npos);
  config = {};
  config.max_depth_mm = config.min_depth_mm;
  r = OpticalTracker::create(config);
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("max_depth_mm"), std::string::npos);
  config = {};
  config.led_slot_s = std::numeric_limits<double>::quiet_NaN();
  EXPECT_FALSE(OpticalTracker::create(config));
  EXPECT_TRUE(OpticalTracker::create());
}

TEST(OpticalTool, FactoriesAndValidation) {
  const OpticalTool stylus = make_stylus_tool(7);
  EXPECT_EQ(stylus.id(), 7u);
  ASSERT_EQ(stylus.led_count(), 16u);
  for (const Eigen::Vector3d& n : stylus.n_leds_in_tool()) EXPECT_NEAR(n.norm(), 1.0, 1e-15);
  EXPECT_EQ(make_reference_tool().led_count(), 4u);

  const std::array<Eigen::Vector3d, 2> two{Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 0, 0)};
  auto r = OpticalTool::create(0, two, two, 1.0, Eigen::Vector3d::Zero());
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("2 LEDs"), std::string::npos);
  const std::array<Eigen::Vector3d, 3> p{Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 0, 0), Eigen::Vector3d(0, 1, 0)};
  const std::array<Eigen::Vector3d, 3> n{Eigen::Vector3d(0, 0, 2), Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(0, 0, 1)};
  r = OpticalTool::create(0, p, n, 1.0, Eigen::Vector3d::Zero());
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("LED 1 emission direction"), std::string::npos);
  EXPECT_FALSE(OpticalTool::create(0, p, p, 2.0, Eigen::Vector3d::Zero()));  // half-angle > pi/2
}

TEST(OpticalTracker, MeasurementVolumeIsTheDocumentedFrustum) {
  const OpticalTracker tracker = default_tracker();
  EXPECT_TRUE(tracker.in_measurement_volume(Eigen::Vector3d(0, 0, 1500)));
  EXPECT_FALSE(tracker.in_measurement_volume(Eigen::Vector3d(0, 0, 590)));
  EXPECT_FALSE(tracker.in_measurement_volume(Eigen::Vector3d(0, 0, 2410)));
  const double x_edge = 1000.0 * std::tan(deg_to_rad(30.0));  // 577 mm
  EXPECT_TRUE(tracker.in_measurement_volume(Eigen::Vector3d(x_edge - 1.0, 0, 1000)));
  EXPECT_FALSE(tracker.in_measurement_volume(Eigen::Vector3d(x_edge + 1.0, 0, 1000)));
  const double y_edge = 1000.0 * std::tan(deg_to_rad(25.0));  // 466 mm
  EXPECT_TRUE(tracker.in_measurement_volume(Eigen::Vector3d(0, -(y_edge - 1.0), 1000)));
  EXPECT_FALSE(tracker.in_measurement_volume(Eigen::Vector3d(0, -(y_edge + 1.0), 1000)));
}

TEST(OpticalTracker, EmissionConeMustContainBothCameras) {
  // LED on the axis at 1000 mm; the cameras are atan(400/1000) = 21.8 deg off its axis.
  // Tilting its emission direction by theta towards -x puts the right camera
  // theta + 21.8 deg off: visible up to theta = 60 - 21.8 = 38.2 deg.
  const OpticalTracker tracker = default_tracker();
  const Eigen::Vector3d p_led_opt(0, 0, 1000);
  const double half_angle = deg_to_rad(60.0);
  const auto tilted = [](double deg) {
    return Eigen::Vector3d(-std::sin(deg_to_rad(deg)), 0.0, -std::cos(deg_to_rad(deg)));
  };
  EXPECT_TRUE(tracker.led_visible(p_led_opt, tilted(0.0), half_angle, {}));
  EXPECT_TRUE(tracker.led_visible(p_led_opt, tilted(37.5), half_angle, {}));
  EXPECT_FALSE(tracker.led_visible(p_led_opt, tilted(39.0), half_angle, {}));
  EXPECT_FALSE(tracker.led_visible(p_led_opt, tilted(-39.0), half_angle, {}));             // the left camera now
  EXPECT_FALSE(tracker.led_visible(p_led_opt, Eigen::Vector3d(0, 0, 1), half_angle, {}));  // facing away
}

TEST(OpticalTracker, ToolFacingTheCamerasSeesAllLeds) {
  const OpticalTracker tracker = default_tracker();
  std::mt19937_64 rng(1);
  for (const OpticalTool& tool : {make_stylus_tool(), make_reference_tool()}) {
    const OpticalMeasurement m = tracker.measure(tool, facing_pose(Eigen::Vector3d(-40, 0, 1500)), 0.0, {}, rng);
    EXPECT_EQ(m.sample.status, TrackingStatus::Ok);
    EXPECT_EQ(m.visible_count, tool.led_count());
    EXPECT_EQ(m.visible_leds.count(), tool.led_count());
    EXPECT_EQ(m.sample.source, Source::Optical);
    EXPECT_EQ(m.sample.sensor_id, tool.id());
    EXPECT_LT(translation_distance_mm(m.sample.pose, facing_pose(Eigen::Vector3d(-40, 0, 1500))), 2.0);
    EXPECT_TRUE(std::isfinite(m.fre_rms_mm));
    EXPECT_GT(m.fre_rms_mm, 0.0);
    EXPECT_EQ(m.sample.device_quality, m.fre_rms_mm);
    EXPECT_TRUE(std::isfinite(m.sample.error_mm));
  }
}

TEST(OpticalTracker, ToolTurnedAwaySeesNothingAndIsMissing) {
  const OpticalTracker tracker = default_tracker();
  std::mt19937_64 rng(2);
  // Identity rotation: the LEDs emit along opt +z, away from the bar.
  const OpticalMeasurement m = tracker.measure(
      make_stylus_tool(), *Pose::from_rotation(Eigen::Matrix3d::Identity(), Eigen::Vector3d(0, 0, 1500)), 0.0, {}, rng);
  EXPECT_EQ(m.visible_count, 0u);
  EXPECT_TRUE(m.visible_leds.none());
  EXPECT_EQ(m.sample.status, TrackingStatus::Missing);
  EXPECT_FALSE(is_usable(m.sample.status));
  EXPECT_EQ(m.sample.pose.translation(), Eigen::Vector3d::Zero());  // identity, not a stale pose
  EXPECT_TRUE(std::isinf(m.sample.error_mm));
  EXPECT_TRUE(std::isnan(m.fre_rms_mm));
}

TEST(OpticalTracker, ToolOutsideTheVolumeIsMissing) {
  const OpticalTracker tracker = default_tracker();
  std::mt19937_64 rng(3);
  const OpticalMeasurement m =
      tracker.measure(make_stylus_tool(), facing_pose(Eigen::Vector3d(0, 0, 3000)), 0.0, {}, rng);
  EXPECT_EQ(m.visible_count, 0u);
  EXPECT_EQ(m.sample.status, TrackingStatus::Missing);
}

TEST(OpticalTracker, OccluderInFrontHidesOnlyTheLedsBehindIt) {
  // Stylus facing the bar at 1500 mm; LED x in opt is x_tool - 40: -40..50 mm. A thin
  // plate 20-30 mm in front of it covers opt x >= 25 mm. A ray to the right camera drifts
  // at most 400 * 39 / 1509 = 10.3 mm towards +x before it leaves the plate, so LEDs at
  // x <= 10 stay visible (5 mm margin) and those at x >= 30 are hidden.
  const OpticalTracker tracker = noise_free_tracker();
  const OpticalTool tool = make_stylus_tool();
  const Pose T_opt_tool = facing_pose(Eigen::Vector3d(-40, 0, 1500));
  const Box plate{*Pose::from_rotation(Eigen::Matrix3d::Identity(), Eigen::Vector3d(162.5, 0, 1475)),
                  Eigen::Vector3d(137.5, 100.0, 5.0)};
  const std::array<Occluder, 1> scene{plate};
  std::mt19937_64 rng(4);
  const OpticalMeasurement m = tracker.measure(tool, T_opt_tool, 0.0, scene, rng);
  std::size_t expected_visible = 0;
  for (std::size_t i = 0; i < tool.led_count(); ++i) {
    const double x_opt = (T_opt_tool * tool.p_leds_in_tool()[i]).x();
    ASSERT_TRUE(x_opt <= 10.0 + 1e-9 || x_opt >= 30.0 - 1e-9) << "LED " << i << " too close to the shadow edge";
    const bool behind = x_opt >= 25.0;
    EXPECT_EQ(m.visible_leds.test(i), !behind) << "LED " << i << " at x = " << x_opt;
    if (!behind) ++expected_visible;
  }
  EXPECT_EQ(expected_visible, 10u);
  EXPECT_EQ(m.visible_count, expected_visible);
  EXPECT_EQ(m.sample.status, TrackingStatus::Ok);  // 10 LEDs are plenty
  EXPECT_LT(translation_distance_mm(m.sample.pose, T_opt_tool), 1e-9);

  // The same plate behind the tool hides nothing.
  const std::array<Occluder, 1> behind_scene{
      Box{*Pose::from_rotation(Eigen::Matrix3d::Identity(), Eigen::Vector3d(162.5, 0, 1600)), plate.half_extents_mm}};
  EXPECT_EQ(tracker.measure(tool, T_opt_tool, 0.0, behind_scene, rng).visible_count, 16u);
}

TEST(OpticalTracker, FewerThanThreeVisibleLedsIsMissing) {
  // Reference tool facing the bar at 1000 mm: LEDs at opt (0,0), (70,0), (0,-55), (-35,45).
  // Spheres 10 mm in front of LEDs hide them (both camera rays pass within 4 mm of the centre).
  const OpticalTracker tracker = default_tracker();
  const OpticalTool tool = make_reference_tool();
  const Pose T_opt_tool = facing_pose(Eigen::Vector3d(0, 0, 1000));
  const auto finger_over = [&](std::size_t led) {
    const Eigen::Vector3d c = T_opt_tool * tool.p_leds_in_tool()[led] - Eigen::Vector3d(0, 0, 10);
    return Occluder{Capsule{c, c, 8.0}};
  };
  std::mt19937_64 rng(5);
  const std::array<Occluder, 1> one{finger_over(1)};
  const OpticalMeasurement three = tracker.measure(tool, T_opt_tool, 0.0, one, rng);
  EXPECT_EQ(three.visible_count, 3u);
  EXPECT_FALSE(three.visible_leds.test(1));
  EXPECT_EQ(three.sample.status, TrackingStatus::Ok);

  const std::array<Occluder, 2> two{finger_over(1), finger_over(2)};
  const OpticalMeasurement m = tracker.measure(tool, T_opt_tool, 0.0, two, rng);
  EXPECT_EQ(m.visible_count, 2u);
  EXPECT_TRUE(m.visible_leds.test(0));
  EXPECT_TRUE(m.visible_leds.test(3));
  EXPECT_EQ(m.sample.status, TrackingStatus::Missing);
  EXPECT_TRUE(std::isinf(m.sample.error_mm));
}

TEST(OpticalTracker, BlockingTheRayToOneCameraHidesTheLed) {
  // A 5 mm sphere half-way between LED 0 (opt (0, 0, 1000)) and one camera. The nearest
  // other ray, LED 1's to the same camera, passes about 35 mm from it.
  const OpticalTracker tracker = noise_free_tracker();
  const OpticalTool tool = make_reference_tool();
  const Pose T_opt_tool = facing_pose(Eigen::Vector3d(0, 0, 1000));
  const Eigen::Vector3d p_led0_opt = T_opt_tool * tool.p_leds_in_tool()[0];
  std::mt19937_64 rng(11);
  for (std::size_t camera = 0; camera < 2; ++camera) {
    const Eigen::Vector3d mid = 0.5 * (p_led0_opt + tracker.camera_position_opt(camera));
    const std::array<Occluder, 1> scene{Capsule{mid, mid, 5.0}};
    const OpticalMeasurement m = tracker.measure(tool, T_opt_tool, 0.0, scene, rng);
    EXPECT_EQ(m.visible_count, 3u) << "camera " << camera;
    EXPECT_FALSE(m.visible_leds.test(0)) << "camera " << camera;
    EXPECT_EQ(m.sample.status, TrackingStatus::Ok);
  }
}

TEST(OpticalTracker, CollinearVisibleLedsAreMissing) {
  const std::array<Eigen::Vector3d, 4> p{Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(30, 0, 0), Eigen::Vector3d(60, 0, 0),
                                         Eigen::Vector3d(90, 0, 0)};
  std::array<Eigen::Vector3d, 4> n{};
  n.fill(Eigen::Vector3d::UnitZ());
  auto bar = OpticalTool::create(3, p, n, deg_to_rad(60.0), Eigen::Vector3d::Zero());
  ASSERT_TRUE(bar) << bar.error().message;
  std::mt19937_64 rng(6);
  const OpticalMeasurement m =
      noise_free_tracker().measure(*bar, facing_pose(Eigen::Vector3d(0, 0, 1200)), 0.0, {}, rng);
  EXPECT_EQ(m.visible_count, 4u);
  EXPECT_EQ(m.sample.status, TrackingStatus::Missing);
}

TEST(OpticalTracker, NoiseFreePoseIsRecoveredExactly) {
  const OpticalTracker tracker = noise_free_tracker();
  const OpticalTool tool = make_stylus_tool();
  // Facing the bar, tilted 20 deg about x and 15 deg about y, off-centre.
  const Eigen::Matrix3d R = kFacing * Eigen::AngleAxisd(deg_to_rad(20.0), Eigen::Vector3d::UnitX()).toRotationMatrix() *
                            Eigen::AngleAxisd(deg_to_rad(-15.0), Eigen::Vector3d::UnitY()).toRotationMatrix();
  const Pose T_opt_tool = *Pose::from_rotation(R, Eigen::Vector3d(120, -60, 1300));
  std::mt19937_64 rng(7);
  const OpticalMeasurement m = tracker.measure(tool, T_opt_tool, 0.0, {}, rng);
  ASSERT_EQ(m.sample.status, TrackingStatus::Ok);
  EXPECT_GE(m.visible_count, 10u);
  EXPECT_LT(translation_distance_mm(m.sample.pose, T_opt_tool), 1e-9);
  EXPECT_LT(rotation_distance_rad(m.sample.pose, T_opt_tool), 1e-9);
  EXPECT_LT(m.fre_rms_mm, 1e-9);
}

TEST(OpticalTracker, TipAccuracyIsInTheFlashpointRangeAndGrowsWithDepth) {
  const OpticalTracker tracker = default_tracker();
  const OpticalTool tool = make_stylus_tool();
  std::mt19937_64 rng(8);
  const double near_mm = tip_rms_mm(tracker, tool, facing_pose(Eigen::Vector3d(-40, 0, 700)), 600, rng);
  const double far_mm = tip_rms_mm(tracker, tool, facing_pose(Eigen::Vector3d(-40, 0, 2200)), 600, rng);
  EXPECT_GT(near_mm, 0.3);
  EXPECT_LT(near_mm, 1.5);
  EXPECT_GT(far_mm, 0.3);
  EXPECT_LT(far_mm, 1.5);
  EXPECT_GT(far_mm, 2.0 * near_mm);  // depth noise grows with range squared
  RecordProperty("tip_rms_mm_at_700", std::to_string(near_mm));
  RecordProperty("tip_rms_mm_at_2200", std::to_string(far_mm));
}

TEST(OpticalTracker, ReportedErrorMatchesTheEmpiricalOriginError) {
  // At 700 mm the LED noise is nearly isotropic, so the FWM prediction should hold.
  const OpticalTracker tracker = default_tracker();
  const OpticalTool tool = make_stylus_tool();
  const Pose T_opt_tool = facing_pose(Eigen::Vector3d(-40, 0, 700));
  std::mt19937_64 rng(9);
  double sum_sq = 0.0;
  double predicted = 0.0;
  const int trials = 600;
  for (int k = 0; k < trials; ++k) {
    const OpticalMeasurement m = tracker.measure(tool, T_opt_tool, 0.0, {}, rng);
    sum_sq += (m.sample.pose.translation() - T_opt_tool.translation()).squaredNorm();
    predicted += m.sample.error_mm / trials;
  }
  const double empirical = std::sqrt(sum_sq / trials);
  EXPECT_NEAR(predicted, empirical, 0.15 * empirical);
}

TEST(OpticalTracker, UpdateRateFallsWithLedCount) {
  const OpticalTracker tracker = default_tracker();  // 1 ms per LED, no overhead
  const std::array<std::size_t, 1> stylus{16};
  const std::array<std::size_t, 2> stylus_and_reference{16, 4};
  const std::array<std::size_t, 1> thirty_two{32};
  const std::array<std::size_t, 2> two_styli{16, 16};
  EXPECT_DOUBLE_EQ(tracker.tool_update_rate_hz(stylus), 62.5);
  EXPECT_DOUBLE_EQ(tracker.tool_update_rate_hz(stylus_and_reference), 50.0);
  EXPECT_DOUBLE_EQ(tracker.tool_update_rate_hz(thirty_two), 0.5 * tracker.tool_update_rate_hz(stylus));
  EXPECT_DOUBLE_EQ(tracker.tool_update_rate_hz(two_styli), tracker.tool_update_rate_hz(thirty_two));
  EXPECT_DOUBLE_EQ(tracker.frame_period_s(stylus), 0.016);
  EXPECT_TRUE(std::isinf(tracker.tool_update_rate_hz({})));

  OpticalTrackerConfig config;
  config.frame_overhead_s = 0.004;
  const OpticalTracker with_overhead = *OpticalTracker::create(config);
  EXPECT_DOUBLE_EQ(with_overhead.tool_update_rate_hz(stylus), 50.0);
  EXPECT_LT(with_overhead.tool_update_rate_hz(stylus_and_reference), with_overhead.tool_update_rate_hz(stylus));
}

TEST(OpticalTracker, TimestampsCarryLatencyAndClockOffset) {
  OpticalTrackerConfig config;
  config.latency_s = 0.035;
  config.clock_offset_s = -2.5;
  config.device_id = 4;
  const OpticalTracker tracker = *OpticalTracker::create(config);
  std::mt19937_64 rng(10);
  for (const Pose& T : {facing_pose(Eigen::Vector3d(0, 0, 1000)), Pose::identity()}) {  // Ok and Missing
    const OpticalMeasurement m = tracker.measure(make_stylus_tool(), T, 10.0, {}, rng);
    EXPECT_DOUBLE_EQ(m.sample.time.device_s, 7.5);
    EXPECT_DOUBLE_EQ(m.sample.time.host_s, 10.035);
    EXPECT_EQ(m.sample.device_id, 4u);
  }
}

TEST(OpticalTracker, SameSeedGivesTheSameMeasurements) {
  const OpticalTracker tracker = default_tracker();
  const OpticalTool tool = make_stylus_tool();
  const Pose T_opt_tool = facing_pose(Eigen::Vector3d(30, 20, 1800));
  const auto run = [&](std::uint64_t seed) {
    std::mt19937_64 rng(seed);
    std::vector<Eigen::Vector3d> out;
    out.reserve(20);
    for (int k = 0; k < 20; ++k)
      out.push_back(tracker.measure(tool, T_opt_tool, 0.0, {}, rng).sample.pose.translation());
    return out;
  };
  const std::vector<Eigen::Vector3d> a = run(42);
  const std::vector<Eigen::Vector3d> b = run(42);
  const std::vector<Eigen::Vector3d> c = run(43);
  EXPECT_EQ(a, b);
  EXPECT_NE(a, c);
  EXPECT_NE(a[0], a[1]);  // noise differs from call to call
}

// ---- latency as stated and as it is; a bent marker --------------------------------------------

TEST(OpticalTrackerConfig, StatedLatencyIsTheTrueOneUnlessSet) {
  OpticalTrackerConfig config;
  config.latency_s = 0.026;
  EXPECT_EQ(config.stated_latency(), 0.026);
  config.stated_latency_s = 0.020;
  EXPECT_EQ(config.stated_latency(), 0.020);
  ASSERT_TRUE(OpticalTracker::create(config));
  config.stated_latency_s = -0.02;
  auto bad = OpticalTracker::create(config);
  ASSERT_FALSE(bad);
  EXPECT_NE(bad.error().message.find("stated_latency_s = -0.02 must be >= 0"), std::string::npos)
      << bad.error().message;
  config.stated_latency_s.reset();
  config.latency_jitter_s = -0.001;
  bad = OpticalTracker::create(config);
  ASSERT_FALSE(bad);
  EXPECT_NE(bad.error().message.find("latency_jitter_s = -0.001 must be >= 0"), std::string::npos)
      << bad.error().message;
}

TEST(OpticalTracker, HostDelayIsTheLatencyPlusAUniformJitter) {
  OpticalTrackerConfig config;
  config.latency_s = 0.020;
  const OpticalTracker steady = *OpticalTracker::create(config);
  std::mt19937_64 rng(3), same(3);
  EXPECT_EQ(steady.draw_host_delay_s(rng), 0.020);
  EXPECT_EQ(rng(), same());  // nothing drawn without jitter
  config.latency_jitter_s = 0.003;
  const OpticalTracker jittery = *OpticalTracker::create(config);
  double sum = 0.0, lo = 1.0, hi = 0.0;
  const int n = 20000;
  for (int k = 0; k < n; ++k) {
    const double d = jittery.draw_host_delay_s(rng);
    lo = std::min(lo, d);
    hi = std::max(hi, d);
    sum += d;
  }
  EXPECT_GE(lo, 0.020);
  EXPECT_LT(hi, 0.023);
  EXPECT_NEAR(sum / n, 0.0215, 3e-5);  // sd of the mean: 0.003 / sqrt(12 n) = 6e-6
}

TEST(OpticalTool, LedDisplacementIsValidatedAndLeavesTheDesignGeometry) {
  const OpticalTool tool = make_reference_tool(4);
  const std::array<Eigen::Vector3d, 3> too_few{};
  auto wrong = tool.with_led_displacement(too_few);
  ASSERT_FALSE(wrong);
  EXPECT_EQ(wrong.error().message, "tool 4: 3 LED displacements for 4 LEDs");
  std::array<Eigen::Vector3d, 4> d{};
  d.fill(Eigen::Vector3d::Zero());
  d[2] = Eigen::Vector3d(0.0, std::numeric_limits<double>::quiet_NaN(), 0.0);
  auto nan = tool.with_led_displacement(d);
  ASSERT_FALSE(nan);
  EXPECT_EQ(nan.error().message, "tool 4: LED 2 displacement has a NaN or Inf coordinate");
  d[2] = Eigen::Vector3d(0.3, -0.4, 1.2);
  auto bent = tool.with_led_displacement(d);
  ASSERT_TRUE(bent) << bent.error().message;
  for (std::size_t i = 0; i < 4; ++i) {
    EXPECT_EQ(bent->p_leds_in_tool()[i], tool.p_leds_in_tool()[i]) << i;
    EXPECT_EQ(tool.led_displacement_mm()[i], Eigen::Vector3d::Zero()) << i;  // the original is straight
  }
  EXPECT_EQ(bent->led_displacement_mm()[2], d[2]);
  EXPECT_EQ(bent->p_led_actual_in_tool(2), tool.p_leds_in_tool()[2] + d[2]);
}

TEST(OpticalTracker, AMarkerWithNoDisplacementMeasuresAsTheStraightOne) {
  const OpticalTracker tracker = default_tracker();
  const OpticalTool straight = make_stylus_tool();
  std::array<Eigen::Vector3d, 16> zero{};
  zero.fill(Eigen::Vector3d::Zero());
  const OpticalTool unbent = *straight.with_led_displacement(zero);
  const Pose T_opt_tool = facing_pose(Eigen::Vector3d(-40, 20, 1400));
  std::mt19937_64 a(12), b(12);
  for (int k = 0; k < 20; ++k) {
    const OpticalMeasurement ma = tracker.measure(straight, T_opt_tool, 0.0, {}, a);
    const OpticalMeasurement mb = tracker.measure(unbent, T_opt_tool, 0.0, {}, b);
    ASSERT_EQ(ma.sample.pose.matrix(), mb.sample.pose.matrix());
    ASSERT_EQ(ma.fre_rms_mm, mb.fre_rms_mm);
  }
}

TEST(OpticalTracker, ABentMarkerBiasesThePoseByWhichLedsAreSeen) {
  // Noise free, reference tool facing the bar at 1000 mm, LED 0 bent by d. The fit maps the
  // centroid of the visible design LEDs onto the centroid of the measured ones, so the
  // fitted pose puts that centroid R d / n off (n visible LEDs, the bent one among them),
  // and a fit without the bent LED is exact.
  const OpticalTracker tracker = noise_free_tracker();
  std::array<Eigen::Vector3d, 4> d{};
  d.fill(Eigen::Vector3d::Zero());
  d[0] = Eigen::Vector3d(0.8, -0.5, 0.6);
  const OpticalTool tool = *make_reference_tool().with_led_displacement(d);
  const Pose T_opt_tool = facing_pose(Eigen::Vector3d(0, 0, 1000));
  const auto finger_over = [&](std::size_t led) {
    const Eigen::Vector3d c = T_opt_tool * tool.p_leds_in_tool()[led] - Eigen::Vector3d(0, 0, 10);
    return Occluder{Capsule{c, c, 8.0}};
  };
  const auto centroid_error_mm = [&](const OpticalMeasurement& m) {
    Eigen::Vector3d c = Eigen::Vector3d::Zero();
    for (std::size_t i = 0; i < tool.led_count(); ++i) {
      if (m.visible_leds.test(i)) c += tool.p_leds_in_tool()[i] / static_cast<double>(m.visible_count);
    }
    return Eigen::Vector3d(m.sample.pose * c - T_opt_tool * c);
  };
  std::mt19937_64 rng(13);
  const Eigen::Vector3d R_d = T_opt_tool.rotation() * d[0];

  const OpticalMeasurement all = tracker.measure(tool, T_opt_tool, 0.0, {}, rng);
  ASSERT_EQ(all.visible_count, 4u);
  EXPECT_LT((centroid_error_mm(all) - R_d / 4.0).norm(), 1e-9);
  EXPECT_GT(all.fre_rms_mm, 0.05);  // the design geometry no longer fits
  EXPECT_GT(translation_distance_mm(all.sample.pose, T_opt_tool), 0.05);

  const std::array<Occluder, 1> over_1{finger_over(1)};
  const OpticalMeasurement three = tracker.measure(tool, T_opt_tool, 0.0, over_1, rng);
  ASSERT_EQ(three.visible_count, 3u);
  EXPECT_LT((centroid_error_mm(three) - R_d / 3.0).norm(), 1e-9);
  // Another set of LEDs, another bias of the tool origin.
  EXPECT_GT(translation_distance_mm(three.sample.pose, all.sample.pose), 0.05);

  const std::array<Occluder, 1> over_0{finger_over(0)};
  const OpticalMeasurement straight = tracker.measure(tool, T_opt_tool, 0.0, over_0, rng);
  ASSERT_EQ(straight.visible_count, 3u);
  EXPECT_FALSE(straight.visible_leds.test(0));
  EXPECT_LT(translation_distance_mm(straight.sample.pose, T_opt_tool), 1e-9);
  EXPECT_LT(rotation_distance_rad(straight.sample.pose, T_opt_tool), 1e-9);
}

}  // namespace
}  // namespace hybridtrack::sim
