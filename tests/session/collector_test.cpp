#include "hybridtrack/session/collector.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "hybridtrack/session/dwell_detector.hpp"

namespace hybridtrack::session {
namespace {

using ::testing::HasSubstr;

Pose pose_of(const Eigen::Vector3d& rotvec_rad, const Eigen::Vector3d& t) {
  return *Pose::from_rotation_vector(rotvec_rad, t);
}

TEST(DwellDetector, AHoldOfTwoSecondsIsOneTrimmedDwell) {
  DwellDetector d;  // 1 s minimum, 0.2 s trim
  std::mt19937 rng(3);
  std::normal_distribution<double> noise(0.0, 0.05);
  std::vector<Dwell> found;
  for (int i = 0; i <= 200; ++i) {  // 40 Hz: still from 0 to 2 s, then moving 100 mm/s
    const double t = i / 40.0;
    const double x = t <= 2.0 ? 0.0 : 100.0 * (t - 2.0);
    const Pose T = pose_of(Eigen::Vector3d::Zero(), Eigen::Vector3d(x + noise(rng), noise(rng), noise(rng)));
    if (auto dwell = d.push(t, T, true)) found.push_back(*dwell);
  }
  if (auto dwell = d.flush()) found.push_back(*dwell);
  ASSERT_EQ(found.size(), 1u);
  EXPECT_DOUBLE_EQ(found[0].t_start_s, 0.2);
  EXPECT_NEAR(found[0].t_end_s, 2.0 - 0.2, 1e-9);
}

TEST(DwellDetector, ShortHoldsGapsAndLostSightAreNoDwells) {
  DwellDetector d;
  const Pose still = Pose::identity();
  for (int i = 0; i < 30; ++i) EXPECT_FALSE(d.push(i / 40.0, still, true));  // 0.725 s
  EXPECT_FALSE(d.push(0.75, still, false));                                 // lost: ends it, too short
  for (int i = 0; i < 30; ++i) EXPECT_FALSE(d.push(1.0 + i / 40.0, still, true));
  // A 0.5 s gap ends the hold (0.725 s long) without a dwell; then 1.5 s still is one.
  for (int i = 0; i <= 60; ++i) (void)d.push(2.3 + i / 40.0, still, true);
  EXPECT_TRUE(d.holding());
  auto dwell = d.flush();
  ASSERT_TRUE(dwell);
  EXPECT_NEAR(dwell->t_start_s, 2.5, 1e-9);
  EXPECT_NEAR(dwell->t_end_s, 3.6, 1e-9);
  // A rotation beyond 2 deg ends a hold as a move does.
  DwellDetector r;
  for (int i = 0; i <= 60; ++i) (void)r.push(i / 40.0, still, true);
  auto turned = r.push(1.6, pose_of(Eigen::Vector3d(0, 0, 0.04), Eigen::Vector3d::Zero()), true);
  ASSERT_TRUE(turned);
  EXPECT_NEAR(turned->t_end_s, 1.3, 1e-9);
}

/// A synthetic session: a stylus (optical channel 1, EM channel 2 at T_tool_sensor) held at
/// `places` for 1.5 s each and moved 0.5 s between them; EM with 0.1 mm noise per axis.
struct Session {
  Pose T_opt_em = pose_of(Eigen::Vector3d(0.2, -0.1, 2.5), Eigen::Vector3d(30, -700, 1200));
  Pose T_tool_sensor = pose_of(Eigen::Vector3d(0, 0.3, 0), Eigen::Vector3d(0, 10, -120));
  std::vector<Pose> places;
  ToolDefinition stylus() const {
    ToolDefinition t;
    t.name = "Stylus";
    t.optical = ToolOpticalPart{};
    ToolSensor s;
    s.name = "tip";
    s.channel = 2;
    t.sensors.push_back(s);
    return t;
  }
  void feed(Collector& c) const {
    std::mt19937 rng(11);
    std::normal_distribution<double> noise(0.0, 0.1);
    double t = 0.0;
    for (std::size_t k = 0; k < places.size(); ++k) {
      for (int i = 0; i < 80; ++i, t += 0.025) {  // 1.5 s still, then 0.5 s moving to the next
        Pose T_opt_tool = places[k];
        if (i >= 60 && k + 1 < places.size()) T_opt_tool = interpolate(places[k], places[k + 1], (i - 59) / 20.0);
        Sample o;
        o.source = Source::Optical;
        o.sensor_id = 1;
        o.status = TrackingStatus::Ok;
        o.pose = T_opt_tool;
        o.time.host_s = t;
        c.push(o);
        Sample e = o;
        e.source = Source::Em;
        e.sensor_id = 2;
        const Pose T_em_sensor = T_opt_em.inverse() * T_opt_tool * T_tool_sensor;
        e.pose = pose_of(T_em_sensor.rotation_vector(),
                         T_em_sensor.translation() + Eigen::Vector3d(noise(rng), noise(rng), noise(rng)));
        c.push(e);
      }
    }
    c.finish();
  }
};

TEST(Collector, DwellsBecomeRecordsWithTheTruePosesAndJitter) {
  Session s;
  for (int k = 0; k < 8; ++k) {
    s.places.push_back(pose_of(Eigen::Vector3d(0.1 * k, -0.05 * k, 0.02 * k), Eigen::Vector3d(60.0 * k, 20.0 * k, -40.0 * k)));
  }
  CollectOptions options;
  options.targets.dwells = 8;
  options.targets.cells = 8;
  options.targets.rotation_spread_deg = 10.0;
  auto c = Collector::create({s.stylus()}, options);
  ASSERT_TRUE(c) << c.error().message;
  s.feed(*c);
  ASSERT_EQ(c->records().size(), 8u);
  for (const DwellRecord& r : c->records()) {
    const Pose& truth = s.places[r.dwell];
    EXPECT_LT(translation_distance_mm(r.T_opt_tool, truth), 1e-9);
    const Pose T_em_sensor = s.T_opt_em.inverse() * truth * s.T_tool_sensor;
    EXPECT_LT(translation_distance_mm(r.T_em_sensor, T_em_sensor), 0.1);  // 0.1 mm noise over ~44 samples
    EXPECT_NEAR(r.em_sd_mm, 0.1, 0.04);
    EXPECT_LT(r.optical_sd_mm, 1e-9);
    EXPECT_NEAR(r.range_mm, T_em_sensor.translation().norm(), 0.2);
    EXPECT_EQ(r.tool, "Stylus");
    EXPECT_EQ(r.sensor, "tip");
  }
  const CollectProgress p = c->progress();
  EXPECT_EQ(p.dwells, 8u);
  EXPECT_EQ(p.cells, 8u);
  EXPECT_GT(p.rotation_spread_deg, 10.0);
  EXPECT_TRUE(p.done()) << p.missing;
  EXPECT_TRUE(p.missing.empty());
  EXPECT_NEAR(p.em_jitter_median_mm, 0.1, 0.03);
  EXPECT_THAT(c->coverage_map(), HasSubstr("#"));
}

TEST(Collector, ProgressSaysWhatIsMissing) {
  Session s;
  s.places = {Pose::identity(), pose_of(Eigen::Vector3d::Zero(), Eigen::Vector3d(5, 0, 0))};
  auto c = Collector::create({s.stylus()});  // defaults: 40 dwells, 12 cells, 30 deg
  ASSERT_TRUE(c);
  s.feed(*c);
  const CollectProgress p = c->progress();
  EXPECT_EQ(p.dwells, 2u);
  EXPECT_FALSE(p.done());
  EXPECT_NEAR(p.share, 0.0, 1e-12);  // no rotation at all
  EXPECT_THAT(p.missing, HasSubstr("Stylus: 38 more dwells"));
  EXPECT_THAT(p.missing, HasSubstr("rotate it more (0 of 30 deg)"));
  EXPECT_THAT(p.missing, HasSubstr("11 more cells"));
}

TEST(Collector, RefusesToolsWithNothingToCalibrateAgainst) {
  ToolDefinition em_only;
  em_only.name = "Catheter";
  ToolSensor s;
  s.name = "tip";
  em_only.sensors.push_back(s);
  auto c = Collector::create({em_only});
  ASSERT_FALSE(c);
  EXPECT_THAT(c.error().message, HasSubstr("no tool has both an optical marker and an EM sensor"));
  CollectOptions bad;
  bad.targets.cell_mm = 0.0;
  Session session;
  EXPECT_THAT(Collector::create({session.stylus()}, bad).error().message, HasSubstr("cell 0 mm > 0"));
}

}  // namespace
}  // namespace hybridtrack::session
