// The calibration files `write_simulation` derives from a run (handeye.csv, freehand.csv),
// checked against the world's ground truth on one shared run of the shipped paper-lab
// scenario (about 10-20 s in release): the grid and plate dwells give the hand-eye rows,
// the free-hand sweep after the rod phase gives the free-hand rows.
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <limits>
#include <map>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "hybridtrack/core/statistics.hpp"
#include "hybridtrack/io/calibration_csv.hpp"
#include "hybridtrack/io/csv_table.hpp"
#include "hybridtrack/registration/hand_eye.hpp"
#include "hybridtrack/sim/scenarios.hpp"
#include "hybridtrack/sim/simulation_files.hpp"
#include "paper_lab_output.hpp"

namespace hybridtrack::sim {
namespace {

/// The free-hand sweep of paper-lab's stylus, with its moves in and out (s).
constexpr double kSweepBeginS = 664.0;
constexpr double kSweepEndS = 994.0;

Pose pose(const io::CsvTable& t, std::size_t row, const std::string& prefix) {
  const Eigen::Quaterniond q(*t.number(row, *t.column(prefix + "qw")), *t.number(row, *t.column(prefix + "qx")),
                             *t.number(row, *t.column(prefix + "qy")), *t.number(row, *t.column(prefix + "qz")));
  return *Pose::from_quaternion(q, testing::csv_point(t, row, prefix), kTextRotationTolerance);
}

/// One paper-lab run shared by the tests of this suite; the world stays for its truth.
class PaperLabFiles : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    auto scene = load_scenario("paper-lab");
    if (!scene) return void(error_ = scene.error().message);
    auto world = SimulatedWorld::create(std::move(*scene));
    if (!world) return void(error_ = world.error().message);
    world_.emplace(std::move(*world));
    auto dir = testing::paper_lab_output();
    if (!dir) return void(error_ = dir.error().message);
    dir_ = *dir;
    for (auto [name, table] :
         {std::pair{"handeye.csv", &handeye_}, {"pairs.csv", &pairs_}, {"freehand.csv", &freehand_}}) {
      auto t = io::CsvTable::read(dir_ / name);
      if (!t) return void(error_ = t.error().message);
      *table = std::move(*t);
    }
  }
  static void TearDownTestSuite() { world_.reset(); }
  void SetUp() override { ASSERT_TRUE(error_.empty()) << error_; }

  static std::size_t sensor_index(const std::string& name) {
    const auto& sensors = world_->em_sensors();
    const auto it = std::find_if(sensors.begin(), sensors.end(), [&](const EmSensorRef& s) { return s.name == name; });
    return static_cast<std::size_t>(it - sensors.begin());
  }
  static std::size_t tool_index(const std::string& name) {
    const auto& tools = world_->scene().tools;
    const auto it = std::find_if(tools.begin(), tools.end(), [&](const ToolSpec& t) { return t.name == name; });
    return static_cast<std::size_t>(it - tools.begin());
  }
  /// True T_opt_tool at `t_s`.
  static Pose true_T_opt_tool(std::size_t tool, double t_s) {
    return world_->scene().T_world_opt.inverse() * world_->T_world_tool(tool, t_s);
  }
  /// True position of an EM sensor in the optical frame at `t_s` (mm).
  static Eigen::Vector3d true_p_opt_sensor(std::size_t sensor, double t_s) {
    return world_->T_opt_em(t_s) * world_->T_em_sensor(sensor, t_s).translation();
  }

  static inline std::string error_;
  static inline std::filesystem::path dir_;
  static inline std::optional<SimulatedWorld> world_;
  static inline std::optional<io::CsvTable> handeye_, pairs_, freehand_;
};

TEST_F(PaperLabFiles, HandEyeHasOneRowPerDwellAndSensorWithTheMarkerPose) {
  const io::CsvTable& he = *handeye_;
  const std::vector<std::string> columns = {"t",      "sensor", "dwell",  "em_x",       "em_y",       "em_z",  "em_qw",
                                            "em_qx",  "em_qy",  "em_qz",  "opt_x",      "opt_y",      "opt_z", "opt_qw",
                                            "opt_qx", "opt_qy", "opt_qz", "em_samples", "opt_samples"};
  EXPECT_EQ(he.columns(), columns);
  ASSERT_EQ(he.row_count(), pairs_->row_count());

  const std::size_t sensor_col = *he.column("sensor");
  const std::size_t dwell_col = *he.column("dwell");
  std::map<std::string, std::vector<int>> dwells;
  std::map<std::string, std::vector<double>> marker_error_mm, marker_error_deg, em_error_mm;
  for (std::size_t r = 0; r < he.row_count(); ++r) {
    const std::string& name = he.cell(r, sensor_col);
    dwells[name].push_back(static_cast<int>(*he.number(r, dwell_col)));
    const std::size_t sensor = sensor_index(name);
    ASSERT_LT(sensor, world_->em_sensors().size()) << name;
    const std::size_t tool = world_->em_sensors()[sensor].tool_index;
    const double t = *he.number(r, *he.column("t"));
    // opt_* is the optical marker (tool) pose itself ...
    const Pose T_opt_tool = pose(he, r, "opt_");
    marker_error_mm[name].push_back(translation_distance_mm(T_opt_tool, true_T_opt_tool(tool, t)));
    marker_error_deg[name].push_back(rotation_distance_deg(T_opt_tool, true_T_opt_tool(tool, t)));
    // ... and composed with the sensor's design offset it is pairs.csv's reference of the point.
    const Pose& T_tool_sensor =
        world_->scene().tools[tool].em_sensors[world_->em_sensors()[sensor].sensor_in_tool].T_tool_sensor;
    ASSERT_EQ(pairs_->cell(r, *pairs_->column("sensor")), name);
    ASSERT_EQ(pairs_->cell(r, *pairs_->column("dwell")), he.cell(r, dwell_col));
    EXPECT_LT(((T_opt_tool * T_tool_sensor).translation() - testing::csv_point(*pairs_, r, "opt_")).norm(), 2e-3)
        << "row " << r;
    // em_* is the averaged device reading of the sensor, the same as pairs.csv's.
    for (const char* c : {"em_x", "em_y", "em_z", "em_qw", "em_qx", "em_qy", "em_qz", "em_samples", "opt_samples"}) {
      EXPECT_EQ(he.cell(r, *he.column(c)), pairs_->cell(r, *pairs_->column(c))) << "row " << r << " " << c;
    }
    em_error_mm[name].push_back(
        (testing::csv_point(he, r, "em_") - world_->T_em_sensor(sensor, t).translation()).norm());
  }
  // One row per stylus grid node and per plate pose and sensor, each dwell once.
  ASSERT_EQ(dwells.size(), 3u);
  for (const auto& [name, expected] :
       std::map<std::string, int>{{"stylus", 125}, {"plate.s1", 100}, {"plate.s2", 100}}) {
    std::vector<int> d = dwells[name];
    std::sort(d.begin(), d.end());
    ASSERT_EQ(d.size(), static_cast<std::size_t>(expected)) << name;
    for (int k = 0; k < expected; ++k) EXPECT_EQ(d[static_cast<std::size_t>(k)], k) << name;
  }
  for (const auto& [name, e] : marker_error_mm) {
    // The marker pose averaged over ~40 frames: far below the 20-103 mm to the sensor point.
    EXPECT_LT(*std::max_element(e.begin(), e.end()), 1.0) << name;
    EXPECT_LT(*std::max_element(marker_error_deg[name].begin(), marker_error_deg[name].end()), 0.5) << name;
    // The EM reading is the sensor's pose, off by the device's (distorted) error only;
    // the plate.s1 sensor is 20.6 mm from its marker origin.
    EXPECT_LT(summarize(em_error_mm[name]).mean, 8.0) << name;
    EXPECT_LT(*std::max_element(em_error_mm[name].begin(), em_error_mm[name].end()), 15.0) << name;
  }
}

TEST_F(PaperLabFiles, HandEyeOfThePlateRecoversTheSensorOffsetAndTheRegistration) {
  // `hybridtrack handeye` input: A X = Y B on the plate's 100 random poses (the stylus grid
  // has one orientation only and cannot determine X).
  const io::CsvTable& he = *handeye_;
  auto all = io::hand_eye_pairs_from_table(he);
  ASSERT_TRUE(all) << all.error().message;
  ASSERT_EQ(all->T_em_sensor.size(), he.row_count());
  std::vector<Pose> A, B;
  for (std::size_t r = 0; r < he.row_count(); ++r) {
    if (he.cell(r, *he.column("sensor")) != "plate.s1") continue;
    A.push_back(all->T_opt_marker[r]);
    B.push_back(all->T_em_sensor[r]);
  }
  auto report = registration::solve_hand_eye(A, B);
  ASSERT_TRUE(report) << report.error().message;
  EXPECT_TRUE(report->usable()) << report->degeneracy();
  const std::size_t plate = tool_index("Plate");
  const Pose& X_true = world_->scene().tools[plate].em_sensors[0].T_tool_sensor;
  EXPECT_LT(translation_distance_mm(report->T_marker_sensor, X_true), 5.0);
  EXPECT_LT(rotation_distance_deg(report->T_marker_sensor, X_true), 2.0);
  EXPECT_LT(translation_distance_mm(report->T_opt_em, world_->T_opt_em(0.0)), 10.0);
  EXPECT_LT(rotation_distance_deg(report->T_opt_em, world_->T_opt_em(0.0)), 2.0);
}

TEST_F(PaperLabFiles, FreehandKeepsSlowMotionOutsideDwellsAndHolds) {
  const io::CsvTable& fh = *freehand_;
  const std::vector<std::string> columns = {
      "t",         "sensor",    "em_x",      "em_y",       "em_z",       "em_qw",
      "em_qx",     "em_qy",     "em_qz",     "opt_x",      "opt_y",      "opt_z",
      "opt_qw",    "opt_qx",    "opt_qy",    "opt_qz",     "speed_mm_s", "angular_speed_deg_s",
      "true_em_x", "true_em_y", "true_em_z", "true_em_qw", "true_em_qx", "true_em_qy",
      "true_em_qz"};
  EXPECT_EQ(fh.columns(), columns);
  const SimulationFileOptions defaults;
  const std::size_t t_col = *fh.column("t");
  const std::size_t sensor_col = *fh.column("sensor");
  std::map<std::string, double> last_t;
  std::size_t stylus_in_sweep = 0, stylus_elsewhere = 0;
  std::vector<double> speed_error;
  for (std::size_t r = 0; r < fh.row_count(); ++r) {
    const double t = *fh.number(r, t_col);
    const std::string& name = fh.cell(r, sensor_col);
    const std::size_t sensor = sensor_index(name);
    ASSERT_LT(sensor, world_->em_sensors().size()) << name;
    const std::size_t tool = world_->em_sensors()[sensor].tool_index;
    // Slow, and thinned to one row per interval and sensor.
    EXPECT_LT(*fh.number(r, *fh.column("speed_mm_s")), defaults.freehand_max_speed_mm_s) << "row " << r;
    EXPECT_LT(*fh.number(r, *fh.column("angular_speed_deg_s")), defaults.freehand_max_angular_speed_deg_s);
    if (last_t.count(name) != 0) {
      EXPECT_GE(t - last_t[name], defaults.freehand_min_interval_s - 1e-6) << "row " << r;
    }
    last_t[name] = t;
    // t is the instant the EM device measured (a cycle of its 144 Hz clock, no latency),
    // and true_em_* the sensor's truth then.
    EXPECT_NEAR(t * 144.0, std::round(t * 144.0), 1e-3) << "row " << r;
    EXPECT_LT((testing::csv_point(fh, r, "true_em_") - world_->T_em_sensor(sensor, t).translation()).norm(), 2e-3)
        << "row " << r;
    // Never in a dwell (pairs.csv has those).
    for (const Dwell& d : world_->scene().tools[tool].T_world_tool.dwells()) {
      ASSERT_FALSE(t >= d.t_begin_s && t <= d.t_end_s) << "row " << r << " t " << t << " in dwell " << d.index;
    }
    if (name == "stylus") ++(t >= kSweepBeginS && t <= kSweepEndS ? stylus_in_sweep : stylus_elsewhere);
    // The speed column is the sensor point's speed (the true one over the measuring span,
    // plus the optical noise).
    const double h = 0.5 * defaults.freehand_speed_span_s;
    const double true_speed = (true_p_opt_sensor(sensor, t + h) - true_p_opt_sensor(sensor, t - h)).norm() / (2.0 * h);
    speed_error.push_back(std::abs(*fh.number(r, *fh.column("speed_mm_s")) - true_speed));
  }
  EXPECT_GE(stylus_in_sweep, 3000u);
  // Outside the sweep the stylus only moves between grid nodes (the parked stylus, a hold,
  // gives no rows): a few slow rows at the ends of each move.
  EXPECT_LT(stylus_elsewhere, 125u * 10u);
  EXPECT_LT(percentile(speed_error, 50.0), 2.5);

  // The same reader as pairs.csv takes the file.
  auto pairs = io::read_calibration_pairs(dir_ / "freehand.csv", {.sensors = {"stylus"}});
  ASSERT_TRUE(pairs) << pairs.error().message;
  EXPECT_EQ(pairs->size(), stylus_in_sweep + stylus_elsewhere);
  EXPECT_TRUE(pairs->has_orientation());
}

TEST_F(PaperLabFiles, FreehandOpticalReferenceIsTheSensorPointAtTheSameInstant) {
  const io::CsvTable& fh = *freehand_;
  const std::size_t sensor = sensor_index("stylus");
  const double frame_s = world_->optical_period_s();
  constexpr double h = 1e-3;  // s, for the true velocity
  std::vector<double> error_mm, error_deg;
  // Time offset tau of the optical reference against the EM instant, least squares over
  // e = opt - p_true(t) ~ v tau: 0 when paired at the same instant, -frame when one
  // optical frame late, -10 ms when paired on host times without the latencies.
  double ev = 0.0, vv = 0.0, ev_late = 0.0;
  for (std::size_t r = 0; r < fh.row_count(); ++r) {
    const double t = *fh.number(r, *fh.column("t"));
    if (fh.cell(r, *fh.column("sensor")) != "stylus" || t < kSweepBeginS || t > kSweepEndS) continue;
    const Pose T_opt_sensor = pose(fh, r, "opt_");
    const Pose T_opt_sensor_true = world_->T_opt_em(t) * pose(fh, r, "true_em_");
    error_mm.push_back(translation_distance_mm(T_opt_sensor, T_opt_sensor_true));
    error_deg.push_back(rotation_distance_deg(T_opt_sensor, T_opt_sensor_true));
    const Eigen::Vector3d v = (true_p_opt_sensor(sensor, t + h) - true_p_opt_sensor(sensor, t - h)) / (2.0 * h);
    const Eigen::Vector3d e = T_opt_sensor.translation() - T_opt_sensor_true.translation();
    ev += e.dot(v);
    vv += v.squaredNorm();
    // The same estimate against the truth one frame later: shows it resolves a frame.
    ev_late += (T_opt_sensor.translation() - true_p_opt_sensor(sensor, t + frame_s)).dot(v);
  }
  ASSERT_GE(error_mm.size(), 3000u);
  // The optical noise of the stylus at the sensor point, about 1.4 m from the camera bar.
  EXPECT_LT(summarize(error_mm).mean, 0.5);
  EXPECT_LT(percentile(error_mm, 95.0), 1.0);
  EXPECT_LT(percentile(error_deg, 95.0), 1.0);
  // sqrt(vv) of ~900 mm/s and ~0.4 mm noise give a standard error of ~0.5 ms.
  ASSERT_GT(std::sqrt(vv), 400.0);
  const double tau_s = ev / vv;
  EXPECT_LT(std::abs(tau_s), 3e-3) << "tau " << tau_s * 1e3 << " ms";
  EXPECT_NEAR(ev_late / vv, -frame_s, 3e-3);
}

TEST(SimulationFiles, WithoutOpticalToolsWritesNoCalibrationFiles) {
  auto scene = load_scenario("paper-lab");
  ASSERT_TRUE(scene) << scene.error().message;
  for (ToolSpec& tool : scene->tools) tool.optical.reset();  // EM only: nothing to pair with
  auto world = SimulatedWorld::create(std::move(*scene));
  ASSERT_TRUE(world) << world.error().message;
  std::random_device rd;
  const auto dir = std::filesystem::temp_directory_path() / ("hybridtrack-simulation-files-em-" + std::to_string(rd()));
  SimulationFileOptions options;
  options.out_dir = dir;
  options.duration_s = 5.0;  // into the grid: stylus dwells, but no optical reference
  auto summary = write_simulation(*world, options);
  ASSERT_TRUE(summary) << summary.error().message;
  EXPECT_GT(summary->em_rows, 0u);
  EXPECT_EQ(summary->handeye_rows, 0u);
  EXPECT_EQ(summary->freehand_rows, 0u);
  for (const char* name : {"pairs.csv", "handeye.csv", "freehand.csv"}) {
    EXPECT_FALSE(std::filesystem::exists(dir / name)) << name;
  }
  EXPECT_TRUE(std::filesystem::exists(dir / "em.csv"));
  std::filesystem::remove_all(dir);
}

TEST(SimulationFiles, AToolNotMovedToCalibrateGivesNoFreehandPairs) {
  // or-case's sweep (2-61 s) gives stylus rows; with freehand_pairs off it gives none.
  std::random_device rd;
  const auto run = [&](bool stylus_pairs) -> std::size_t {
    auto scene = load_scenario("or-case");
    EXPECT_TRUE(scene) << scene.error().message;
    if (!scene) return 0;
    for (ToolSpec& tool : scene->tools) {
      if (tool.name == "Stylus") tool.freehand_pairs = stylus_pairs;
    }
    auto world = SimulatedWorld::create(std::move(*scene));
    EXPECT_TRUE(world) << world.error().message;
    if (!world) return 0;
    const auto dir =
        std::filesystem::temp_directory_path() / ("hybridtrack-simulation-files-fh-" + std::to_string(rd()));
    SimulationFileOptions options;
    options.out_dir = dir;
    options.duration_s = 30.0;
    auto summary = write_simulation(*world, options);
    EXPECT_TRUE(summary) << summary.error().message;
    std::filesystem::remove_all(dir);
    return summary ? summary->freehand_rows : 0;
  };
  EXPECT_GT(run(true), 50u);
  EXPECT_EQ(run(false), 0u);
}

TEST(SimulationFiles, RejectsFreehandOptionsOutOfDomain) {
  auto scene = load_scenario("paper-lab");
  ASSERT_TRUE(scene) << scene.error().message;
  auto world = SimulatedWorld::create(std::move(*scene));
  ASSERT_TRUE(world) << world.error().message;
  const auto dir = std::filesystem::temp_directory_path() / "hybridtrack-simulation-files-never-written";
  const auto check = [&](auto set, const std::string& name) {
    SimulationFileOptions options;
    options.out_dir = dir;
    options.duration_s = 0.1;
    set(options);
    auto summary = write_simulation(*world, options);
    ASSERT_FALSE(summary) << name;
    EXPECT_EQ(summary.error().code, ErrorCode::InvalidArgument);
    EXPECT_NE(summary.error().message.find(name), std::string::npos) << summary.error().message;
  };
  check([](SimulationFileOptions& o) { o.freehand_max_speed_mm_s = 0.0; }, "freehand_max_speed_mm_s");
  check([](SimulationFileOptions& o) { o.freehand_max_angular_speed_deg_s = std::numeric_limits<double>::quiet_NaN(); },
        "freehand_max_angular_speed_deg_s");
  check([](SimulationFileOptions& o) { o.freehand_min_interval_s = -1.0; }, "freehand_min_interval_s");
  check([](SimulationFileOptions& o) { o.freehand_speed_span_s = 1e6; }, "freehand_speed_span_s");
  EXPECT_FALSE(std::filesystem::exists(dir));
}

}  // namespace
}  // namespace hybridtrack::sim
