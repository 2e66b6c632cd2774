// A simulated world as the fusion engine sees it: the sample stream's order, and the
// temporal calibration of the simulated EM latency.
#include "hybridtrack/simdevices/sim_session.hpp"

#include <gtest/gtest.h>

#include <cstddef>

#include "hybridtrack/sim/scenarios.hpp"
#include "hybridtrack/sim/world.hpp"

namespace hybridtrack::simdevices {
namespace {

TEST(SimulatedStream, GivesEverySampleInHostTimeOrderFrameByFrame) {
  auto scene = sim::load_scenario("or-case");
  ASSERT_TRUE(scene.has_value());
  auto world = sim::SimulatedWorld::create(*scene);
  ASSERT_TRUE(world.has_value());
  SimulatedStream stream(*world, 2.0);
  Sample s;
  double last_host = -1.0;
  std::size_t em = 0, optical = 0;
  while (stream.next(s)) {
    EXPECT_GE(s.time.host_s, last_host);
    last_host = s.time.host_s;
    (s.device_id == scene->em.device_id ? em : optical)++;
  }
  EXPECT_EQ(em, 288u * world->em_sensors().size());  // 2 s at 144 Hz
  EXPECT_EQ(optical, 100u * world->optical_tools().size());  // 2 s at 50 Hz
}

TEST(EmLatency, TemporalCalibrationFindsTheSimulatedLatency) {
  auto scene = sim::load_scenario("or-case");
  ASSERT_TRUE(scene.has_value());
  auto world = sim::SimulatedWorld::create(*scene);
  ASSERT_TRUE(world.has_value());
  auto latency = estimate_em_latency(*world, scene->optical.latency_s, 2.0, 32.0);
  ASSERT_TRUE(latency.has_value()) << latency.error().message;
  EXPECT_NEAR(*latency, scene->em.latency_s, 0.003);
}

}  // namespace
}  // namespace hybridtrack::simdevices
