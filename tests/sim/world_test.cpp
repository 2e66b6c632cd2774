#include "hybridtrack/sim/world.hpp"

#include <gtest/gtest.h>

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
