#include "hybridtrack/experiments/detection_experiment.hpp"

#include <gtest/gtest.h>

#include <array>
#include <bit>
#include <cmath>
#include <cstdint>
#include <limits>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "hybridtrack/experiments/detection_metrics.hpp"
#include "hybridtrack/sim/em_field.hpp"
#include "hybridtrack/sim/em_solver.hpp"
#include "hybridtrack/sim/scene_file.hpp"
#include "hybridtrack/simdevices/em_noise_model.hpp"
#include "hybridtrack/simdevices/environment_change.hpp"

namespace hybridtrack::experiments {
namespace {

constexpr std::size_t kPair = 0, kShape = 1, kCrossCheck = 2, kQuality = 3, kTemporal = 4;

/// The time the rod starts to move (s), and when it has arrived next to the tool.
constexpr double kRodMoveStartS = 10.0;
constexpr double kRodArrivedS = 11.0;
/// Where the rod then lies: its axis along world x at y = -80, z = 95 (the sensors' height).
constexpr double kRodY = -80.0, kRodZ = 95.0;
/// The emitter's centre, world z.
constexpr double kEmitterZ = -200.0;
constexpr double kEmPeriodS = 1.0 / 100.0;
constexpr std::size_t kCycles = 2000;  // 20 s at 100 Hz

// A tiny room: emitter 200 mm under the table (z down, "upper" hemisphere), an ideal EM
// device (no coil errors, no earth field) at 100 Hz, camera bar 1.5 m above. One tool,
// "Triad": a 4-LED reference frame with three EM sensors, held still 300 mm above the
// emitter. A steel rod waits 1.5 m away, level with the sensors, and at t = 10 s moves in
// (1 s, along world y, never crossing the tool) to lie 80 mm beside them, where it stays.
constexpr std::string_view kSceneHead = R"toml(
name = "tiny-detection"
seed = 7
duration_s = 20

[optical]
pose = { position_mm = [0, 0, 1500], rotation_deg = [180, 0, 0] }

[em]
pose = { position_mm = [0, 0, -200], rotation_deg = [180, 0, 0] }
rate_hz = 100
hemisphere = "upper"
position_noise_mm = 0.5
noise_range_mm = 305

[[tools]]
name = "Triad"
leds = "reference4"
start = { position_mm = [0, 0, 100] }
[[tools.em_sensor]]
name = "triad.s1"
pose = { position_mm = [-20, 0, -5] }
[[tools.em_sensor]]
name = "triad.s2"
pose = { position_mm = [50, 0, -5] }
[[tools.em_sensor]]
name = "triad.s3"
pose = { position_mm = [0, 55, -5] }
)toml";

constexpr std::string_view kSceneRod = R"toml(
[[distorters]]
name = "steel rod"
type = "rod"
length_mm = 150
diameter_mm = 10
mu_r = 200
segments = 8
axis = [1, 0, 0]
start = { position_mm = [0, -1500, 95] }

[[distorters.trajectory]]
type = "hold"
duration_s = 10
[[distorters.trajectory]]
type = "move"
to = { position_mm = [0, -80, 95] }
duration_s = 1
)toml";

// More tools for `plan_bodies`: an EM-only tool with two sensors, an optical-only stylus,
// and a reference frame with a single EM sensor.
constexpr std::string_view kMoreTools = R"toml(
[[tools]]
name = "Pair"
leds = "none"
start = { position_mm = [-150, 100, 80] }
[[tools.em_sensor]]
name = "pair.s1"
pose = { position_mm = [0, 0, 0] }
[[tools.em_sensor]]
name = "pair.s2"
pose = { position_mm = [80, 0, 0] }

[[tools]]
name = "Stylus"
leds = "stylus16"
start = { position_mm = [150, -100, 120] }

[[tools]]
name = "Single"
leds = "reference4"
start = { position_mm = [150, 150, 100] }
[[tools.em_sensor]]
name = "single.s1"
pose = { position_mm = [0, 0, -5] }
)toml";

/// The world of a scene text; throws (the test fails) when the text or the scene is invalid.
sim::SimulatedWorld world_of(const std::string& text) {
  auto scene = sim::parse_scene(text, "tiny.toml");
  if (!scene) throw std::runtime_error(scene.error().message);
  auto world = sim::SimulatedWorld::create(std::move(*scene));
  if (!world) throw std::runtime_error(world.error().message);
  return std::move(*world);
}

sim::SimulatedWorld tiny_world() {
  return world_of(std::string(kSceneHead) + std::string(kSceneRod));
}
sim::SimulatedWorld four_tool_world() {
  return world_of(std::string(kSceneHead) + std::string(kMoreTools) + std::string(kSceneRod));
}

/// Registration only, with the TRUE T_opt_em: with no model `EmCorrector` passes every
/// reading registered (eq. 1) with status Ok, so all readings are valid and their errors are
/// the device's (here only the moved rod, the emitter being ideal).
field::Calibration true_registration(const sim::SimulatedWorld& world) {
  field::Calibration c;
  c.T_opt_em = world.T_opt_em(0.0);
  c.model = nullptr;
  return c;
}

DetectionExperimentOptions options_for(const sim::SimulatedWorld& world) {
  DetectionExperimentOptions o;
  o.noise = simdevices::noise_model_of(world.scene().em);
  return o;
}

/// One run of the tiny scene, shared by the tests that only read it.
class TinyRun : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    world_ = std::make_unique<sim::SimulatedWorld>(tiny_world());
    const DetectionExperimentOptions o = options_for(*world_);
    auto run = run_detection_experiment(*world_, true_registration(*world_), o);
    ASSERT_TRUE(run) << run.error().message;
    run_ = std::make_unique<DetectionExperiment>(std::move(*run));
  }
  static void TearDownTestSuite() {
    run_.reset();
    world_.reset();
  }
  void SetUp() override { ASSERT_NE(run_, nullptr); }

  static std::unique_ptr<sim::SimulatedWorld> world_;
  static std::unique_ptr<DetectionExperiment> run_;
};
std::unique_ptr<sim::SimulatedWorld> TinyRun::world_;
std::unique_ptr<DetectionExperiment> TinyRun::run_;

TEST_F(TinyRun, OneRecordPerCycleInTimeOrder) {
  EXPECT_DOUBLE_EQ(run_->em_period_s, kEmPeriodS);
  EXPECT_DOUBLE_EQ(run_->optical_period_s, 4 * 1e-3);  // 4 LEDs strobed at 1 ms
  ASSERT_EQ(run_->bodies.size(), 1u);
  ASSERT_EQ(run_->records.size(), kCycles);
  for (std::size_t k = 0; k < run_->records.size(); ++k) {
    EXPECT_NEAR(run_->records[k].t_s, static_cast<double>(k) * kEmPeriodS, 1e-9) << k;
    EXPECT_EQ(run_->records[k].body, 0u);
  }
}

TEST_F(TinyRun, EveryReadingIsValidAndTheToolIsSeen) {
  std::size_t full = 0, optical = 0;
  for (const DetectionRecord& r : run_->records) {
    full += r.valid_sensors == 3 ? 1 : 0;
    optical += r.optical ? 1 : 0;
  }
  EXPECT_EQ(full, run_->records.size());
  EXPECT_EQ(optical, run_->records.size());  // held still in view: an optical pose every cycle
}

TEST_F(TinyRun, FirstEnvironmentChangeIsTheRodMoveStart) {
  const double t = simdevices::first_environment_change_s(*world_);
  EXPECT_GE(t, kRodMoveStartS);
  EXPECT_LE(t, kRodMoveStartS + world_->em_period_s() + 1e-9);
}

TEST(FirstEnvironmentChange, InfiniteWhenNothingMoves) {
  // The same room without the rod.
  const sim::SimulatedWorld world = world_of(std::string(kSceneHead));
  EXPECT_EQ(simdevices::first_environment_change_s(world), std::numeric_limits<double>::infinity());
}

TEST_F(TinyRun, AsCalibratedUntilTheRodMoves) {
  const double t_change = simdevices::first_environment_change_s(*world_);
  std::size_t before = 0, after = 0;
  for (const DetectionRecord& r : run_->records) {
    EXPECT_FALSE(r.emitter_moved);
    if (r.t_s < t_change) {
      ++before;
      EXPECT_TRUE(r.as_calibrated) << r.t_s;
      EXPECT_EQ(r.distorter_to_sensor_mm, std::numeric_limits<float>::infinity()) << r.t_s;
      EXPECT_EQ(r.distorter_to_emitter_mm, std::numeric_limits<float>::infinity()) << r.t_s;
    } else {
      ++after;
      EXPECT_FALSE(r.as_calibrated) << r.t_s;
      EXPECT_TRUE(std::isfinite(r.distorter_to_sensor_mm)) << r.t_s;
      EXPECT_TRUE(std::isfinite(r.distorter_to_emitter_mm)) << r.t_s;
    }
  }
  EXPECT_EQ(before + after, kCycles);
  EXPECT_GE(before, 1000u);
  EXPECT_LE(before, 1001u);
}

TEST_F(TinyRun, DistancesToTheRodOnceItArrived) {
  // The first sensor at world (-20, 0, 95), within the rod's length: 80 mm from its axis.
  // The emitter at (0, 0, -200): 80 mm aside and 295 mm below the axis.
  std::size_t n = 0;
  for (const DetectionRecord& r : run_->records) {
    if (r.t_s < kRodArrivedS) continue;
    ++n;
    EXPECT_NEAR(r.distorter_to_sensor_mm, -kRodY, 1e-3) << r.t_s;
    EXPECT_NEAR(r.distorter_to_emitter_mm, std::hypot(kRodY, kRodZ - kEmitterZ), 1e-3) << r.t_s;
  }
  EXPECT_GE(n, 900u);
}

TEST_F(TinyRun, ErrorIsSmallBeforeAndLargeAfterTheRodArrives) {
  for (const DetectionRecord& r : run_->records) {
    ASSERT_TRUE(std::isfinite(r.error_mm)) << r.t_s;
    EXPECT_LE(r.first_error_mm, r.error_mm) << r.t_s;
    if (r.t_s < kRodMoveStartS) {
      EXPECT_LT(r.error_mm, 0.05) << r.t_s;  // ideal device, rod 1.5 m away
    }
    if (r.t_s >= kRodArrivedS) {
      EXPECT_GT(r.error_mm, 2.0) << r.t_s;
    }
  }
}

TEST_F(TinyRun, FewFalseAlarmsBeforeTheRodMoves) {
  const DetectorPerformance p = performance(
      "combined", run_->records, [](const DetectionRecord&) { return true; },
      [](const DetectionRecord& r) { return r.distorted; });
  ASSERT_GE(p.false_alarm.total, 1000u);
  // Configured rate 2 %; the noise model is conservative, allow for chance.
  EXPECT_LE(p.false_alarm.value(), 0.05) << p.false_alarm.hits << " of " << p.false_alarm.total;
}

TEST_F(TinyRun, RodNextToTheSensorsIsDetected) {
  std::size_t n = 0, distorted = 0, shape_or_cross = 0;
  for (const DetectionRecord& r : run_->records) {
    if (r.t_s < kRodArrivedS) continue;
    ++n;
    if (r.distorted) ++distorted;
    if (r.outcome[kShape].fired || r.outcome[kCrossCheck].fired) ++shape_or_cross;
    // reasons mirror the outcomes, and the combination fires when any detector does.
    for (std::size_t k = 0; k < kDetectorCount; ++k) {
      EXPECT_EQ((r.reasons >> k) & 1u, r.outcome[k].fired ? 1u : 0u) << r.t_s << " " << k;
    }
    EXPECT_EQ(r.distorted, r.reasons != 0) << r.t_s;
  }
  ASSERT_GE(n, 900u);
  EXPECT_GE(static_cast<double>(shape_or_cross) / static_cast<double>(n), 0.9);
  EXPECT_GE(static_cast<double>(distorted) / static_cast<double>(n), 0.9);
}

TEST_F(TinyRun, ActiveDetectorsAreEvaluatedAndTheOthersNot) {
  const ExperimentBody& b = run_->bodies[0];
  EXPECT_EQ(b.active, (1u << kPair) | (1u << kShape) | (1u << kCrossCheck) | (1u << kTemporal));
  for (const DetectionRecord& r : run_->records) {
    EXPECT_FALSE(r.outcome[kQuality].evaluated);
    EXPECT_TRUE(r.outcome[kPair].evaluated) << r.t_s;
    EXPECT_TRUE(r.outcome[kShape].evaluated) << r.t_s;
    EXPECT_EQ(r.outcome[kCrossCheck].evaluated, r.optical) << r.t_s;
    EXPECT_TRUE(r.paper.evaluated) << r.t_s;
  }
}

TEST(RunDetectionExperiment, OneMeasurementPerDistorterDwell) {
  // The rod visits 4 random poses beside the tool (1 s move, 1 s dwell each) from t = 2 s.
  const std::string rod = R"toml(
[[distorters]]
name = "steel rod"
type = "rod"
length_mm = 150
diameter_mm = 10
mu_r = 200
axis = [1, 0, 0]
start = { position_mm = [0, -1500, 95] }
[[distorters.trajectory]]
type = "hold"
duration_s = 2
[[distorters.trajectory]]
type = "random_poses"
center = { position_mm = [0, -110, 95] }
half_extent_mm = [40, 20, 20]
max_angle_deg = 30
count = 4
move_s = 1
dwell_s = 1
seed = 3
)toml";
  sim::SimulatedWorld world = world_of(std::string(kSceneHead) + rod);
  DetectionExperimentOptions o = options_for(world);
  o.t_to_s = 12.0;
  auto run = run_detection_experiment(world, true_registration(world), o);
  ASSERT_TRUE(run) << run.error().message;
  const auto& dwells = world.scene().distorters[0].T_world_distorter.dwells();
  ASSERT_EQ(dwells.size(), 4u);
  std::vector<const DetectionRecord*> measured;
  for (const DetectionRecord& r : run->records) {
    if (r.distorter_dwell >= 0) measured.push_back(&r);
  }
  ASSERT_EQ(measured.size(), 4u);
  for (std::size_t i = 0; i < 4; ++i) {
    EXPECT_EQ(measured[i]->distorter_dwell, static_cast<std::int32_t>(i));
    const double mid = 0.5 * (dwells[i].t_begin_s + dwells[i].t_end_s);
    EXPECT_NEAR(measured[i]->t_s, mid, 0.5 * kEmPeriodS + 1e-9) << i;
    EXPECT_FALSE(measured[i]->as_calibrated);
    EXPECT_TRUE(measured[i]->paper.evaluated);
    EXPECT_TRUE(std::isfinite(measured[i]->distorter_to_sensor_mm));
  }
  const std::array<double, 2> thresholds = {0.5, 1.0};
  const PaperExperiment paper = paper_experiment(*run, 0, thresholds);
  EXPECT_EQ(paper.measurements, 4u);
  EXPECT_EQ(paper.table2.size(), 2u);
  EXPECT_EQ(paper.table2[0].false_alarm.total, 201u);  // t = 0 .. 2 s: at 2 s the rod has not moved yet
}

// ---------------------------------------------------------------------------------------
// plan_bodies

TEST(PlanBodies, ToolsWithEmSensorsBecomeBodies) {
  const sim::SimulatedWorld world = four_tool_world();
  auto bodies = plan_bodies(world, options_for(world));
  ASSERT_TRUE(bodies) << bodies.error().message;
  ASSERT_EQ(bodies->size(), 3u);  // not the optical-only stylus
  EXPECT_EQ((*bodies)[0].tool_index, 0u);
  EXPECT_EQ((*bodies)[1].tool_index, 1u);
  EXPECT_EQ((*bodies)[2].tool_index, 3u);
  EXPECT_EQ((*bodies)[0].body.name, "Triad");
  EXPECT_TRUE((*bodies)[0].tool.has_optical());
  EXPECT_FALSE((*bodies)[1].tool.has_optical());
  EXPECT_TRUE((*bodies)[2].tool.has_optical());
  for (const ExperimentBody& b : *bodies) {
    ASSERT_EQ(b.sensor_index.size(), b.body.sensors.size());
    ASSERT_EQ(b.body.p_sensor_in_body_mm.size(), b.body.sensors.size());
    for (std::size_t s = 0; s < b.sensor_index.size(); ++s) {
      EXPECT_EQ(world.em_sensors()[b.sensor_index[s]].name, b.body.sensors[s]);
      EXPECT_EQ(world.em_sensors()[b.sensor_index[s]].tool_index, b.tool_index);
    }
  }
  EXPECT_EQ((*bodies)[1].body.sensors, (std::vector<std::string>{"pair.s1", "pair.s2"}));
  EXPECT_NEAR(((*bodies)[1].body.p_sensor_in_body_mm[1] - Eigen::Vector3d(80, 0, 0)).norm(), 0.0, 1e-12);
}

TEST(PlanBodies, DetectorsApplyByGeometryAndOptics) {
  const sim::SimulatedWorld world = four_tool_world();
  auto bodies = plan_bodies(world, options_for(world));
  ASSERT_TRUE(bodies) << bodies.error().message;
  ASSERT_EQ(bodies->size(), 3u);
  // No quality threshold: device-quality nowhere.
  EXPECT_EQ((*bodies)[0].active, (1u << kPair) | (1u << kShape) | (1u << kCrossCheck) | (1u << kTemporal));
  EXPECT_EQ((*bodies)[1].active, (1u << kPair) | (1u << kTemporal));        // 2 sensors, no LEDs
  EXPECT_EQ((*bodies)[2].active, (1u << kCrossCheck) | (1u << kTemporal));  // 1 sensor, LEDs
}

TEST(PlanBodies, FiniteQualityThresholdAddsDeviceQuality) {
  const sim::SimulatedWorld world = four_tool_world();
  DetectionExperimentOptions o = options_for(world);
  o.quality_threshold = 0.02;
  auto bodies = plan_bodies(world, o);
  ASSERT_TRUE(bodies) << bodies.error().message;
  ASSERT_EQ(bodies->size(), 3u);
  for (const ExperimentBody& b : *bodies) EXPECT_TRUE(b.active & (1u << kQuality)) << b.body.name;
  EXPECT_EQ(std::popcount((*bodies)[0].active), 5);
  EXPECT_EQ(std::popcount((*bodies)[1].active), 3);
  EXPECT_EQ(std::popcount((*bodies)[2].active), 3);
}

TEST(PlanBodies, FalseAlarmSharesSumToTheRate) {
  const sim::SimulatedWorld world = four_tool_world();
  DetectionExperimentOptions o = options_for(world);
  o.false_alarm_rate = 0.03;
  for (const double quality : {std::numeric_limits<double>::quiet_NaN(), 0.02}) {
    o.quality_threshold = quality;
    auto bodies = plan_bodies(world, o);
    ASSERT_TRUE(bodies) << bodies.error().message;
    for (const ExperimentBody& b : *bodies) {
      double sum = 0.0;
      const double each = 0.03 / std::popcount(b.active);
      for (std::size_t k = 0; k < kDetectorCount; ++k) {
        sum += b.false_alarm_share[k];
        if (b.active & (1u << k)) {
          EXPECT_NEAR(b.false_alarm_share[k], each, 1e-15) << b.body.name << " " << kDetectorNames[k];
        } else {
          EXPECT_EQ(b.false_alarm_share[k], 0.0) << b.body.name << " " << kDetectorNames[k];
        }
      }
      EXPECT_NEAR(sum, 0.03, 1e-15) << b.body.name;
    }
  }
}

TEST(PlanBodies, ChosenDetectorsOnly) {
  const sim::SimulatedWorld world = four_tool_world();
  DetectionExperimentOptions o = options_for(world);
  o.detectors = {"shape", "temporal"};
  auto bodies = plan_bodies(world, o);
  ASSERT_TRUE(bodies) << bodies.error().message;
  ASSERT_EQ(bodies->size(), 3u);
  EXPECT_EQ((*bodies)[0].active, (1u << kShape) | (1u << kTemporal));
  EXPECT_EQ((*bodies)[1].active, 1u << kTemporal);  // shape needs 3 sensors
  EXPECT_EQ((*bodies)[2].active, 1u << kTemporal);
  EXPECT_DOUBLE_EQ((*bodies)[0].false_alarm_share[kShape], o.false_alarm_rate / 2);
  EXPECT_DOUBLE_EQ((*bodies)[1].false_alarm_share[kTemporal], o.false_alarm_rate);
}

TEST(PlanBodies, UnknownDetectorIsNamed) {
  const sim::SimulatedWorld world = tiny_world();
  DetectionExperimentOptions o = options_for(world);
  o.detectors = {"shape", "magnetometer"};
  auto bodies = plan_bodies(world, o);
  ASSERT_FALSE(bodies);
  EXPECT_EQ(bodies.error().code, ErrorCode::InvalidArgument);
  EXPECT_NE(bodies.error().message.find("magnetometer"), std::string::npos) << bodies.error().message;
}

TEST(PlanBodies, FailsWithoutEmSensors) {
  const std::string text = R"toml(
name = "optical-only"
seed = 1
duration_s = 2
[optical]
pose = { position_mm = [0, 0, 1500], rotation_deg = [180, 0, 0] }
[em]
pose = { position_mm = [0, 0, -200], rotation_deg = [180, 0, 0] }
hemisphere = "upper"
[[tools]]
name = "Stylus"
leds = "stylus16"
start = { position_mm = [0, 0, 100] }
)toml";
  const sim::SimulatedWorld world = world_of(text);
  auto bodies = plan_bodies(world, options_for(world));
  ASSERT_FALSE(bodies);
  EXPECT_NE(bodies.error().message.find("EM sensor"), std::string::npos) << bodies.error().message;
}

// ---------------------------------------------------------------------------------------
// run_detection_experiment: options

TEST(RunDetectionExperiment, UnknownDetectorFailsNamingIt) {
  sim::SimulatedWorld world = tiny_world();
  DetectionExperimentOptions o = options_for(world);
  o.detectors = {"pair-distance", "Shape"};
  auto run = run_detection_experiment(world, true_registration(world), o);
  ASSERT_FALSE(run);
  EXPECT_EQ(run.error().code, ErrorCode::InvalidArgument);
  EXPECT_NE(run.error().message.find("'Shape'"), std::string::npos) << run.error().message;
}

TEST(RunDetectionExperiment, FalseAlarmRateOutsideTheOpenUnitIntervalFails) {
  sim::SimulatedWorld world = tiny_world();
  for (const double rate : {0.0, 1.0, std::numeric_limits<double>::quiet_NaN()}) {
    DetectionExperimentOptions o = options_for(world);
    o.false_alarm_rate = rate;
    auto run = run_detection_experiment(world, true_registration(world), o);
    ASSERT_FALSE(run) << rate;
    EXPECT_NE(run.error().message.find("false-alarm rate"), std::string::npos) << run.error().message;
  }
}

TEST(RunDetectionExperiment, EvaluatesOnlyTheTimeWindow) {
  sim::SimulatedWorld world = tiny_world();
  DetectionExperimentOptions o = options_for(world);
  o.detectors = {"pair-distance"};
  o.t_from_s = 1.0;
  o.t_to_s = 2.0;
  auto run = run_detection_experiment(world, true_registration(world), o);
  ASSERT_TRUE(run) << run.error().message;
  ASSERT_EQ(run->records.size(), 100u);
  EXPECT_NEAR(run->records.front().t_s, 1.0, 1e-9);
  EXPECT_NEAR(run->records.back().t_s, 2.0 - kEmPeriodS, 1e-9);
  EXPECT_EQ(run->bodies[0].active, 1u << kPair);
  for (const DetectionRecord& r : run->records) {
    EXPECT_TRUE(r.outcome[kPair].evaluated);
    EXPECT_FALSE(r.outcome[kShape].evaluated);
    EXPECT_FALSE(r.outcome[kTemporal].evaluated);
  }
}

}  // namespace
}  // namespace hybridtrack::experiments
