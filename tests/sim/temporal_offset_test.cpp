// The simulated trackers' timestamps against temporal calibration: in or-case the EM device
// stamps its samples 10 ms after the measurement and the optical one 20 ms after, so the
// speed cross-correlation of the stylus's EM sensor and its optical pose (mapped to the
// sensor's point) must find the EM stamps 10 ms early.
#include <gtest/gtest.h>

#include <cstddef>
#include <cstdio>
#include <string>
#include <vector>

#include "hybridtrack/registration/temporal_calibration.hpp"
#include "hybridtrack/sim/scenarios.hpp"
#include "hybridtrack/sim/world.hpp"

namespace hybridtrack::sim {
namespace {

TEST(SimulatedTimestamps, TemporalCalibrationFindsTheLatencyDifference) {
  auto scene = load_scenario("or-case");
  ASSERT_TRUE(scene) << scene.error().message;
  const double em_latency = scene->em.latency_s;
  const double optical_latency = scene->optical.latency_s;
  auto world = SimulatedWorld::create(std::move(*scene));
  ASSERT_TRUE(world) << world.error().message;

  std::size_t tool = 0, sensor = 0;
  for (std::size_t i = 0; i < world->em_sensors().size(); ++i) {
    if (world->em_sensors()[i].name == "stylus.s1") {
      sensor = i;
      tool = world->em_sensors()[i].tool_index;
    }
  }
  const Eigen::Vector3d p_sensor_in_tool =
      world->scene().tools[tool].em_sensors[world->em_sensors()[sensor].sensor_in_tool].T_tool_sensor.translation();

  // The free-hand calibration sweep (2-62 s; the forearm first blocks the view later).
  std::vector<double> em_t, opt_t;
  std::vector<Eigen::Vector3d> em_p, opt_p, em_true, opt_true;
  std::vector<EmReading> em;
  std::vector<OpticalReading> optical;
  for (double t = 2.0; t < 32.0; t += world->em_period_s()) {
    world->em_cycle(t, em);
    const Sample& s = em[sensor].sample;
    if (s.status != TrackingStatus::Ok) continue;
    em_t.push_back(s.time.host_s);
    em_p.push_back(s.pose.translation());
    em_true.push_back(em[sensor].T_em_sensor_true.translation());
  }
  for (double t = 2.0; t < 32.0; t += world->optical_period_s()) {
    world->optical_frame(t, optical);
    for (const OpticalReading& r : optical) {
      if (r.tool_index != tool || r.measurement.sample.status != TrackingStatus::Ok) continue;
      opt_t.push_back(r.measurement.sample.time.host_s);
      opt_p.push_back(r.measurement.sample.pose * p_sensor_in_tool);
      opt_true.push_back(r.T_opt_tool_true * p_sensor_in_tool);
    }
  }
  ASSERT_GT(em_t.size(), 3000u);
  ASSERT_GT(opt_t.size(), 1000u);
  // With the true positions the offset comes out exact; the trackers' noise and the EM
  // field's distortion bias it by about a millisecond at the default speed window.
  auto truth = registration::estimate_time_offset(opt_t, opt_true, em_t, em_true);
  ASSERT_TRUE(truth) << truth.error().message;
  EXPECT_NEAR(truth->lag_s, em_latency - optical_latency, 1e-4);
  auto r = registration::estimate_time_offset(opt_t, opt_p, em_t, em_p);
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_TRUE(r->usable()) << r->degeneracy();
  std::printf("[ measured ] or-case stylus.s1: lag %.4f s (true %.4f s), correlation %.3f\n", r->lag_s,
              em_latency - optical_latency, r->correlation);
  EXPECT_NEAR(r->lag_s, em_latency - optical_latency, 0.002) << "correlation " << r->correlation;
}

}  // namespace
}  // namespace hybridtrack::sim
