#include "hybridtrack/simdevices/simulated_tracker.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "hybridtrack/sim/scenarios.hpp"
#include "hybridtrack/simdevices/emulator_source.hpp"
#include "hybridtrack/simdevices/sim_session.hpp"

namespace hybridtrack::simdevices {
namespace {

using std::chrono::milliseconds;

std::unique_ptr<sim::SimulatedWorld> or_case() {
  auto scene = sim::load_scenario("or-case");
  EXPECT_TRUE(scene) << scene.error().message;
  auto world = sim::SimulatedWorld::create(std::move(*scene));
  EXPECT_TRUE(world) << world.error().message;
  return std::make_unique<sim::SimulatedWorld>(std::move(*world));
}

bool same(const Sample& a, const Sample& b) {
  return a.sensor_id == b.sensor_id && a.status == b.status && a.source == b.source &&
         a.pose.translation() == b.pose.translation() &&
         a.pose.rotation().coeffs() == b.pose.rotation().coeffs() && a.time.host_s == b.time.host_s &&
         a.time.device_s == b.time.device_s;
}

// The two devices as trackers, read in any interleaving, give exactly the samples of the
// deterministic stream `run --speed 0` uses, device by device.
TEST(SimulatedTracker, EachDeviceGivesExactlyTheStreamsSamples) {
  constexpr double kEnd = 1.0;
  auto reference_world = or_case();
  SimulatedStream stream(*reference_world, kEnd);
  std::vector<Sample> want_em, want_optical;
  for (Sample s; stream.next(s);) (s.source == Source::Em ? want_em : want_optical).push_back(s);
  ASSERT_GT(want_em.size(), 100u);
  ASSERT_GT(want_optical.size(), 20u);

  auto world = or_case();
  auto shared = std::make_shared<SharedWorld>(*world);
  const auto far_ahead = [] { return 1e9; };  // every frame is due: no waiting
  const sim::Scene& scene = world->scene();
  auto em = SimulatedTracker::create(shared, {{"sim em", scene.em.device_id, Source::Em, 3, far_ahead}, kEnd, 1.0});
  auto optical = SimulatedTracker::create(
      shared, {{"sim optical", scene.optical.device_id, Source::Optical, 3, far_ahead}, kEnd, 1.0});
  ASSERT_TRUE(em) << em.error().message;
  ASSERT_TRUE(optical) << optical.error().message;
  for (auto* t : {em->get(), optical->get()}) {
    ASSERT_TRUE(t->open());
    ASSERT_TRUE(t->start());
  }
  EXPECT_EQ((*em)->sensor_ids().size(), world->em_sensors().size());
  EXPECT_EQ((*optical)->sensor_ids().size(), world->optical_tools().size());

  std::vector<Sample> got_em, got_optical, frame;
  while (got_em.size() < want_em.size() || got_optical.size() < want_optical.size()) {
    // Three EM frames per optical frame, as in no particular real order.
    for (int k = 0; k < 3 && got_em.size() < want_em.size(); ++k) {
      ASSERT_TRUE((*em)->read(frame, milliseconds(10)));
      got_em.insert(got_em.end(), frame.begin(), frame.end());
    }
    if (got_optical.size() < want_optical.size()) {
      ASSERT_TRUE((*optical)->read(frame, milliseconds(10)));
      got_optical.insert(got_optical.end(), frame.begin(), frame.end());
    }
  }
  ASSERT_EQ(got_em.size(), want_em.size());
  ASSERT_EQ(got_optical.size(), want_optical.size());
  for (std::size_t k = 0; k < want_em.size(); ++k) {
    ASSERT_TRUE(same(got_em[k], want_em[k]))
        << "EM sample " << k << ": sensor " << got_em[k].sensor_id << " vs " << want_em[k].sensor_id << ", status "
        << to_string(got_em[k].status) << " vs " << to_string(want_em[k].status) << ", host " << got_em[k].time.host_s
        << " vs " << want_em[k].time.host_s << ", x " << got_em[k].pose.translation().x() << " vs "
        << want_em[k].pose.translation().x();
  }
  for (std::size_t k = 0; k < want_optical.size(); ++k) {
    ASSERT_TRUE(same(got_optical[k], want_optical[k])) << "optical sample " << k;
  }

  // Past the end the device is silent: Missing, never a repeated pose.
  ASSERT_TRUE((*em)->read(frame, milliseconds(1)));
  for (const Sample& s : frame) EXPECT_EQ(s.status, TrackingStatus::Missing);
}

TEST(SimulatedTracker, WaitsForTheSessionClock) {
  auto world = or_case();
  auto shared = std::make_shared<SharedWorld>(*world);
  double now = -1.0;  // before the first frame's host time
  auto em = SimulatedTracker::create(
      shared, {{"sim em", 1, Source::Em, 3, [&] { return now; }}, 1.0, 1000.0});
  ASSERT_TRUE(em);
  ASSERT_TRUE((*em)->open());
  ASSERT_TRUE((*em)->start());
  std::vector<Sample> frame;
  ASSERT_TRUE((*em)->read(frame, milliseconds(1)));  // 1 s away at speed 1000: more than 1 ms
  EXPECT_TRUE(frame.empty());
  now = 0.5;
  ASSERT_TRUE((*em)->read(frame, milliseconds(1)));
  EXPECT_EQ(frame.size(), world->em_sensors().size());
}

TEST(SimulatedTracker, RefusesBadOptionsNamingThem) {
  auto world = or_case();
  auto shared = std::make_shared<SharedWorld>(*world);
  const auto clock = [] { return 0.0; };
  EXPECT_THAT(SimulatedTracker::create(shared, {{"x", 1, Source::Fused, 3, clock}, 1.0, 1.0}).error().message,
              ::testing::HasSubstr("source must be em or optical, got fused"));
  EXPECT_THAT(SimulatedTracker::create(shared, {{"x", 1, Source::Em, 3, {}}, 1.0, 1.0}).error().message,
              ::testing::HasSubstr("needs the session clock"));
  EXPECT_THAT(SimulatedTracker::create(shared, {{"x", 1, Source::Em, 3, clock}, 0.0, 1.0}).error().message,
              ::testing::HasSubstr("end time must be > 0 s, got 0"));
}

TEST(SimEmulatorSource, MeasuresTheWorldsDevices) {
  auto reference = or_case();
  std::vector<sim::EmReading> em;
  reference->em_cycle(0.25, em);

  auto source = SimEmulatorSource::create(or_case(), Source::Em);
  ASSERT_TRUE(source) << source.error().message;
  EXPECT_EQ((*source)->sensor_count(), em.size());
  EXPECT_DOUBLE_EQ((*source)->period_s(), reference->em_period_s());
  std::vector<Sample> out;
  (*source)->measure(0.25, out);
  ASSERT_EQ(out.size(), em.size());
  for (std::size_t k = 0; k < em.size(); ++k) EXPECT_TRUE(same(out[k], em[k].sample));

  auto optical = SimEmulatorSource::create(or_case(), Source::Optical);
  ASSERT_TRUE(optical);
  EXPECT_EQ((*optical)->sensor_count(), reference->optical_tools().size());
  EXPECT_FALSE(SimEmulatorSource::create(or_case(), Source::None));
}

}  // namespace
}  // namespace hybridtrack::simdevices
