#include "hybridtrack/sim/world.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <optional>
#include <string>
#include <vector>

#include "hybridtrack/sim/scenarios.hpp"

namespace hybridtrack::sim {
namespace {

/// A small world: one tool with a 16-LED stylus and one EM sensor, 300 mm above an ideal
/// emitter (no coil errors, no noise, no distorters), camera 1.5 m above.
Scene ideal_scene() {
  Scene s;
  s.name = "ideal";
  s.duration_s = 2.0;
  s.T_world_opt = *Pose::from_rotation_vector(Eigen::Vector3d(deg_to_rad(180.0), 0, 0), Eigen::Vector3d(0, 0, 1500));
  s.T_world_em = Trajectory::constant(
      *Pose::from_rotation_vector(Eigen::Vector3d(deg_to_rad(180.0), 0, 0), Eigen::Vector3d(0, 0, -200)));
  s.em.position_noise_mm = 0.0;
  s.em.hemisphere = Hemisphere::Upper;
  ToolSpec tool;
  tool.name = "Stylus";
  tool.optical = make_stylus_tool(0);
  tool.em_sensors.push_back(EmSensorSpec{"stylus", *Pose::from_rotation_vector(Eigen::Vector3d(0.1, 0.2, 0.3),
                                                                              Eigen::Vector3d(-100, 0, 0))});
  TrajectoryBuilder b(*Pose::from_rotation_vector(Eigen::Vector3d(0, 0, 0.2), Eigen::Vector3d(20, -30, 100)));
  EXPECT_TRUE(b.move_to(*Pose::from_rotation_vector(Eigen::Vector3d(0.1, 0, 0.4), Eigen::Vector3d(60, 10, 150)), 2.0));
  tool.T_world_tool = b.build();
  s.tools.push_back(std::move(tool));
  return s;
}

TEST(SimulatedWorld, IdealEmDeviceReportsTheTruePose) {
  auto world = SimulatedWorld::create(ideal_scene());
  ASSERT_TRUE(world) << world.error().message;
  std::vector<EmReading> em;
  for (const double t : {0.0, 0.7, 1.9}) {
    world->em_cycle(t, em);
    ASSERT_EQ(em.size(), 1u);
    EXPECT_EQ(em[0].sample.status, TrackingStatus::Ok);
    EXPECT_EQ(em[0].sample.source, Source::Em);
    EXPECT_LT(translation_distance_mm(em[0].sample.pose, em[0].T_em_sensor_true), 1e-6);
    EXPECT_LT(rotation_distance_rad(em[0].sample.pose, em[0].T_em_sensor_true), 1e-6);
    // The truth is the chain T_em_world * T_world_tool * T_tool_sensor.
    const Pose expected = world->T_world_em(t).inverse() * world->T_world_tool(0, t) *
                          world->scene().tools[0].em_sensors[0].T_tool_sensor;
    EXPECT_LT(translation_distance_mm(em[0].T_em_sensor_true, expected), 1e-9);
    EXPECT_DOUBLE_EQ(em[0].sample.time.host_s, t + world->scene().em.latency_s);
  }
}

TEST(SimulatedWorld, OpticalToolSeenWithTruthInTheCameraFrame) {
  auto world = SimulatedWorld::create(ideal_scene());
  ASSERT_TRUE(world);
  std::vector<OpticalReading> opt;
  world->optical_frame(1.0, opt);
  ASSERT_EQ(opt.size(), 1u);
  EXPECT_EQ(opt[0].measurement.sample.status, TrackingStatus::Ok);
  const Pose expected = world->scene().T_world_opt.inverse() * world->T_world_tool(0, 1.0);
  EXPECT_LT(translation_distance_mm(opt[0].T_opt_tool_true, expected), 1e-9);
  EXPECT_LT(translation_distance_mm(opt[0].measurement.sample.pose, expected), 3.0);
  EXPECT_DOUBLE_EQ(world->optical_period_s(), 16 * 1e-3);  // 16 LEDs strobed at 1 ms
}

TEST(SimulatedWorld, ADistorterNearTheSensorMovesTheReportedPose) {
  Scene s = ideal_scene();
  DistorterSpec rod;
  rod.name = "rod";
  rod.shape = InducedRod{Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitX(), 150.0, 10.0, 200.0, 8};
  rod.T_world_distorter = Trajectory::constant(*Pose::from_rotation_vector(Eigen::Vector3d::Zero(),
                                                                           Eigen::Vector3d(-80, 60, 100)));
  s.distorters.push_back(rod);
  auto world = SimulatedWorld::create(s);
  ASSERT_TRUE(world);
  std::vector<EmReading> em;
  world->em_cycle(0.0, em);
  const double error = translation_distance_mm(em[0].sample.pose, em[0].T_em_sensor_true);
  EXPECT_GT(error, 1.0);
  EXPECT_LT(error, 30.0);
  // The device does not know: its status stays Ok, only its field residual grows.
  EXPECT_EQ(em[0].sample.status, TrackingStatus::Ok);
  EXPECT_GT(em[0].sample.device_quality, 1e-4);
}

TEST(SimulatedWorld, SameSeedSameReadingsOtherSeedOther) {
  auto scene = load_scenario("or-case");
  ASSERT_TRUE(scene) << scene.error().message;
  auto a = SimulatedWorld::create(*scene);
  auto b = SimulatedWorld::create(*scene);
  scene->seed += 1;
  auto c = SimulatedWorld::create(*scene);
  ASSERT_TRUE(a && b && c);
  std::vector<EmReading> ea, eb, ec;
  for (int i = 0; i < 50; ++i) {
    const double t = 70.0 + i * a->em_period_s();
    a->em_cycle(t, ea);
    b->em_cycle(t, eb);
    c->em_cycle(t, ec);
  }
  for (std::size_t k = 0; k < ea.size(); ++k) {
    EXPECT_EQ(ea[k].sample.pose.matrix(), eb[k].sample.pose.matrix());
    EXPECT_NE(ea[k].sample.pose.matrix(), ec[k].sample.pose.matrix());
  }
}

TEST(SimulatedWorld, OutOfRangeSensorIsFlagged) {
  Scene s = ideal_scene();
  s.em.max_range_mm = 200.0;  // the sensor is ~300 mm away
  auto world = SimulatedWorld::create(s);
  ASSERT_TRUE(world);
  std::vector<EmReading> em;
  world->em_cycle(0.0, em);
  EXPECT_EQ(em[0].sample.status, TrackingStatus::OutOfVolume);
}

TEST(SimulatedWorld, RejectsBadDeviceSettings) {
  Scene s = ideal_scene();
  s.em.rate_hz = 0.0;
  auto w = SimulatedWorld::create(s);
  ASSERT_FALSE(w);
  EXPECT_NE(w.error().message.find("em.rate_hz"), std::string::npos);
}

// ---- the EM device's imperfections ---------------------------------------------------------

/// ideal_scene() with the device's noise on, `duration_s` long (the tool holds after 2 s).
Scene noisy_scene(double duration_s) {
  Scene s = ideal_scene();
  s.duration_s = duration_s;
  s.em.position_noise_mm = 0.5;
  return s;
}

/// The noise the device added to a reading: measured minus noise-free coupling (fu).
Eigen::Matrix3d noise_of(const SimulatedWorld& world, const EmReading& r) {
  return r.coupling - subtract_background(measure_raw_cycle(world.emitter(), world.environment(), r.T_em_sensor_true));
}

TEST(SimulatedWorldImperfections, BurstsScaleTheNoiseAndLeaveItsDrawsUnchanged) {
  Scene quiet = noisy_scene(120.0);
  Scene loud = quiet;
  loud.em.burst_rate_per_min = 3.0;
  loud.em.burst_duration_s = 1.5;
  loud.em.burst_noise_factor = 8.0;
  auto a = SimulatedWorld::create(quiet);
  auto b = SimulatedWorld::create(loud);
  ASSERT_TRUE(a && b) << (a ? b.error().message : a.error().message);
  EXPECT_TRUE(a->em_noise_bursts().empty());
  ASSERT_GE(b->em_noise_bursts().size(), 2u);
  std::vector<EmReading> ea, eb;
  std::size_t inside = 0, outside = 0;
  for (int k = 0; k < 120 * 144; ++k) {
    const double t = k * a->em_period_s();
    a->em_cycle(t, ea);
    b->em_cycle(t, eb);
    const double factor = b->em_noise_factor(t);
    if (factor == 1.0) {
      ++outside;
      ASSERT_EQ(ea[0].coupling, eb[0].coupling) << t;  // the very same draws
    } else {
      ++inside;
      ASSERT_EQ(factor, 8.0);
      const Eigen::Matrix3d na = noise_of(*a, ea[0]), nb = noise_of(*b, eb[0]);
      ASSERT_LT((nb - 8.0 * na).norm(), 1e-9 * nb.norm() + 1e-12) << t;
    }
  }
  EXPECT_GT(inside, 144u);  // at least a second of bursts
  EXPECT_GT(outside, inside);
}

TEST(SimulatedWorldImperfections, BurstsArrivePoissonFromTheSceneSeed) {
  Scene s = noisy_scene(36000.0);  // 10 h at 1 per minute: about 600 bursts of 2 s
  s.em.burst_rate_per_min = 1.0;
  s.em.burst_duration_s = 2.0;
  auto world = SimulatedWorld::create(s);
  ASSERT_TRUE(world) << world.error().message;
  const std::vector<NoiseBurst>& bursts = world->em_noise_bursts();
  // 600 +- 4 sigma starts, less the few within 2 s of the one before (merged: about 3 %).
  EXPECT_GT(bursts.size(), 480u);
  EXPECT_LT(bursts.size(), 700u);
  double covered = 0.0;
  for (std::size_t k = 0; k < bursts.size(); ++k) {
    EXPECT_GE(bursts[k].t_end_s - bursts[k].t_begin_s, 2.0 - 1e-9);
    if (k > 0) {
      EXPECT_GT(bursts[k].t_begin_s, bursts[k - 1].t_end_s);  // sorted, disjoint
    }
    covered += bursts[k].t_end_s - bursts[k].t_begin_s;
  }
  // Share of time inside a burst: 1 - exp(-rate * length) = 1 - exp(-1/30) = 3.28 %.
  EXPECT_NEAR(covered / 36000.0, 1.0 - std::exp(-1.0 / 30.0), 0.006);
  EXPECT_EQ(world->em_noise_factor(bursts[3].t_begin_s + 0.5), s.em.burst_noise_factor);
  EXPECT_EQ(world->em_noise_factor(bursts[3].t_end_s + 1e-9), 1.0);
  EXPECT_EQ(world->em_noise_factor(-1.0), 1.0);

  auto again = SimulatedWorld::create(s);
  s.seed += 1;
  auto other = SimulatedWorld::create(s);
  ASSERT_TRUE(again && other);
  ASSERT_EQ(again->em_noise_bursts().size(), bursts.size());
  EXPECT_EQ(again->em_noise_bursts()[10].t_begin_s, bursts[10].t_begin_s);
  EXPECT_NE(other->em_noise_bursts()[0].t_begin_s, bursts[0].t_begin_s);
}

TEST(SimulatedWorldImperfections, LatencyJitterDelaysHostTimesUniformlyAndKeepsThemInOrder) {
  Scene plain = noisy_scene(60.0);
  plain.em.clock_offset_s = 0.25;
  Scene jittery = plain;
  jittery.em.latency_jitter_s = 0.004;
  jittery.optical.latency_jitter_s = 0.003;
  auto a = SimulatedWorld::create(plain);
  auto b = SimulatedWorld::create(jittery);
  ASSERT_TRUE(a && b);
  std::vector<EmReading> ea, eb;
  double sum = 0.0, previous = -1.0, lo = 1.0, hi = -1.0;
  const int cycles = 5000;
  for (int k = 0; k < cycles; ++k) {
    const double t = k * a->em_period_s();
    a->em_cycle(t, ea);
    b->em_cycle(t, eb);
    ASSERT_EQ(ea[0].coupling, eb[0].coupling);  // the noise draws do not see the jitter
    EXPECT_EQ(eb[0].sample.time.device_s, t + 0.25);
    EXPECT_EQ(ea[0].sample.time.host_s, t + plain.em.latency_s);
    const double delay = eb[0].sample.time.host_s - t - jittery.em.latency_s;
    lo = std::min(lo, delay);
    hi = std::max(hi, delay);
    sum += delay;
    EXPECT_GE(eb[0].sample.time.host_s, previous);
    previous = eb[0].sample.time.host_s;
  }
  EXPECT_GE(lo, -1e-12);
  EXPECT_LT(hi, 0.004);
  EXPECT_GT(hi, 0.0039);
  EXPECT_NEAR(sum / cycles, 0.002, 1e-4);  // uniform: mean jitter / 2 (sd 1.6e-5 here)

  std::vector<OpticalReading> oa, ob;
  sum = 0.0;
  const int frames = 2000;
  for (int k = 0; k < frames; ++k) {
    const double t = k * a->optical_period_s();
    a->optical_frame(t, oa);
    b->optical_frame(t, ob);
    ASSERT_EQ(oa[0].measurement.sample.pose.matrix(), ob[0].measurement.sample.pose.matrix());
    const double delay = ob[0].measurement.sample.time.host_s - t - jittery.optical.latency_s;
    ASSERT_GE(delay, -1e-12);
    ASSERT_LT(delay, 0.003);
    sum += delay;
  }
  EXPECT_NEAR(sum / frames, 0.0015, 1e-4);
}

TEST(SimulatedWorldImperfections, JitterLongerThanACycleNeverReordersHostTimes) {
  Scene s = noisy_scene(30.0);
  s.em.latency_jitter_s = 0.02;  // three cycles at 144 Hz
  auto world = SimulatedWorld::create(s);
  ASSERT_TRUE(world);
  std::vector<EmReading> em;
  double previous = -1.0;
  std::size_t held = 0;
  for (int k = 0; k < 2000; ++k) {
    world->em_cycle(k * world->em_period_s(), em);
    ASSERT_GE(em[0].sample.time.host_s, previous) << k;
    held += em[0].sample.time.host_s == previous ? 1 : 0;  // arrived with the cycle before
    previous = em[0].sample.time.host_s;
  }
  EXPECT_GT(held, 50u);
  // Going back in true time starts over: the host time is that cycle's own again.
  world->em_cycle(0.0, em);
  EXPECT_LT(em[0].sample.time.host_s, s.em.latency_s + 0.02);
}

TEST(SimulatedWorldImperfections, CoilGainsDriftLinearlyFromTimeZero) {
  Scene s = ideal_scene();
  s.duration_s = 7200.0;
  s.em.coil_gain_error = Eigen::Vector3d(0.004, -0.004, 0.002);
  s.em.coil_tilt_rad = Eigen::Vector3d(0.004, -0.002, 0.004);
  s.em.gain_drift_per_hour = Eigen::Vector3d(0.003, -0.002, 0.001);
  auto world = SimulatedWorld::create(s);
  ASSERT_TRUE(world);
  std::vector<EmReading> em;
  world->em_cycle(0.0, em);
  EXPECT_EQ(world->emitter().coil_matrix, coil_matrix_with_errors(s.em.coil_gain_error, s.em.coil_tilt_rad));
  const Pose sensor = em[0].T_em_sensor_true;
  const std::optional<Pose> at_start = world->noise_free_reading(sensor);
  world->em_cycle(1800.0, em);  // half an hour: half the hourly drift
  const Eigen::Vector3d half_hour = s.em.coil_gain_error + 0.5 * s.em.gain_drift_per_hour;
  EXPECT_LT((world->emitter().coil_matrix - coil_matrix_with_errors(half_hour, s.em.coil_tilt_rad)).norm(), 1e-15);
  world->em_cycle(7200.0, em);
  const std::optional<Pose> after_two_hours = world->noise_free_reading(sensor);
  ASSERT_TRUE(at_start && after_two_hours);
  // 0.2-0.6 % of gain moves a sensor about 300 mm out by a few tenths of a mm.
  const double moved = translation_distance_mm(*at_start, *after_two_hours);
  EXPECT_GT(moved, 0.1);
  EXPECT_LT(moved, 3.0);

  // Without drift the coil matrix stays put.
  s.em.gain_drift_per_hour = Eigen::Vector3d::Zero();
  auto still = SimulatedWorld::create(s);
  ASSERT_TRUE(still);
  still->em_cycle(7200.0, em);
  EXPECT_EQ(still->emitter().coil_matrix, coil_matrix_with_errors(s.em.coil_gain_error, s.em.coil_tilt_rad));
}

TEST(SimulatedWorldImperfections, ValuesOutsideTheirDomainsAreNamed) {
  const auto message = [](const Scene& s) {
    auto w = SimulatedWorld::create(s);
    return w ? std::string("created") : w.error().message;
  };
  Scene s = noisy_scene(3600.0);
  s.em.noise_tail_dof = 1.5;
  EXPECT_THAT(message(s), ::testing::HasSubstr("em.noise_tail_dof = 1.5 must be 0 (Gaussian) or > 2"));
  s = noisy_scene(3600.0);
  s.em.burst_rate_per_min = -1.0;
  EXPECT_THAT(message(s), ::testing::HasSubstr("em.burst_rate_per_min = -1 must be >= 0"));
  s = noisy_scene(3600.0);
  s.em.burst_duration_s = 0.0;
  EXPECT_THAT(message(s), ::testing::HasSubstr("em.burst_duration_s = 0 must be > 0"));
  s = noisy_scene(3600.0);
  s.em.burst_noise_factor = 0.5;
  EXPECT_THAT(message(s), ::testing::HasSubstr("em.burst_noise_factor = 0.5 must be >= 1"));
  s = noisy_scene(3600.0);
  s.em.latency_jitter_s = -0.001;
  EXPECT_THAT(message(s), ::testing::HasSubstr("em.latency_jitter_s = -0.001 must be >= 0"));
  s = noisy_scene(3600.0);
  s.em.gain_drift_per_hour = Eigen::Vector3d(0.0, -1.5, 0.0);
  EXPECT_THAT(message(s), ::testing::HasSubstr("em coil 1: gain 1 + coil_gain_error 0 + gain_drift_per_hour -1.5"));
  s = noisy_scene(3600.0);
  s.optical.latency_jitter_s = -1.0;
  EXPECT_THAT(message(s), ::testing::HasSubstr("optical tracker latency_jitter_s = -1 must be >= 0"));
}

TEST(Scenarios, BuiltinsLoadAndUnknownNamesAreListed) {
  EXPECT_EQ(builtin_scenario_names(), (std::vector<std::string>{"or-case", "paper-lab"}));
  for (const auto& name : builtin_scenario_names()) {
    auto scene = load_scenario(name);
    ASSERT_TRUE(scene) << name << ": " << scene.error().message;
    EXPECT_EQ(scene->name, name);
  }
  auto missing = load_scenario("no-such-scenario");
  ASSERT_FALSE(missing);
  EXPECT_NE(missing.error().message.find("or-case, paper-lab"), std::string::npos);
}

}  // namespace
}  // namespace hybridtrack::sim
