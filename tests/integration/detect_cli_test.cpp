// End-to-end tests of `hybridtrack detect --in`: constructed recordings with known
// distortions, a real NDI Aurora recording with injected faults, and bad input.
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "cli_runner.hpp"
#include "hybridtrack/io/csv_table.hpp"

namespace {

using hybridtrack::testing::Cli;
using hybridtrack::testing::run;

constexpr char kBody3[] = R"({"name": "Probe", "sensors": [
  {"name": "s1", "position_mm": [0, 0, 0]},
  {"name": "s2", "position_mm": [80, 0, 0]},
  {"name": "s3", "position_mm": [30, 60, 0]}]})";

/// A recording of the 3-sensor probe moving slowly about 300 mm from the emitter at 40 Hz
/// with 0.2 mm per-axis noise; in frames [bad_from, bad_to) sensor s3 is pushed 5 mm along
/// the body's y: away from the s1-s2 line, so the s1-s2 distance (the paper's pair) stays as
/// it is. (Out of the plane, along z, no 3-sensor position check could see it: three
/// points have 3 n - 6 = 3 residual degrees of freedom, the three distances, and a push
/// along the normal changes them only to second order.)
std::string probe_recording(int frames, int bad_from, int bad_to, bool quality = false) {
  std::mt19937 rng(7);
  std::normal_distribution<double> noise(0.0, 0.2);
  const std::vector<Eigen::Vector3d> layout{{0, 0, 0}, {80, 0, 0}, {30, 60, 0}};
  std::string csv = quality ? "t,sensor,x,y,z,quality\n" : "t,sensor,x,y,z\n";
  for (int f = 0; f < frames; ++f) {
    const double t = f / 40.0;
    const Eigen::Matrix3d R = Eigen::AngleAxisd(0.2 * std::sin(0.3 * t), Eigen::Vector3d::UnitZ()).toRotationMatrix();
    const Eigen::Vector3d origin(-40.0 + 10.0 * std::sin(0.2 * t), 0.0, -290.0);
    for (int s = 0; s < 3; ++s) {
      Eigen::Vector3d p = origin + R * layout[static_cast<std::size_t>(s)];
      if (s == 2 && f >= bad_from && f < bad_to) p += R * Eigen::Vector3d(0.0, 5.0, 0.0);
      p += Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
      csv += fmt::format("{:.4f},s{},{:.4f},{:.4f},{:.4f}", t, s + 1, p.x(), p.y(), p.z());
      if (quality) csv += fmt::format(",{:.3f}", (f >= bad_from && f < bad_to) ? 0.9 : 0.1);
      csv += '\n';
    }
  }
  return csv;
}

/// Rows of detections.csv: t, distorted, reasons.
struct Row {
  double t = 0.0;
  bool distorted = false;
  std::string reasons;
};
std::vector<Row> read_detections(const std::string& path) {
  auto table = hybridtrack::io::CsvTable::read(path);
  EXPECT_TRUE(table.has_value()) << (table ? "" : table.error().message);
  std::vector<Row> rows;
  if (!table) return rows;
  const std::size_t c_t = *table->column("t"), c_d = *table->column("distorted"), c_r = *table->column("reasons");
  for (std::size_t i = 0; i < table->row_count(); ++i) {
    rows.push_back({*table->number(i, c_t), table->cell(i, c_d) == "1", table->cell(i, c_r)});
  }
  return rows;
}

class DetectCli : public Cli {};

TEST_F(DetectCli, ShapeCheckFlagsAPushedSensorAndStaysQuietOtherwise) {
  write("probe.json", kBody3);
  write("rec.csv", probe_recording(400, 300, 320));
  const auto r =
      run(fmt::format("detect --in {} --body {} --out {}", path("rec.csv"), path("probe.json"), path("out")));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto rows = read_detections(path("out/detections.csv"));
  ASSERT_EQ(rows.size(), 400u);
  int alarms_before = 0, flagged_bad = 0;
  for (int f = 0; f < 300; ++f) alarms_before += rows[static_cast<std::size_t>(f)].distorted ? 1 : 0;
  for (int f = 300; f < 320; ++f) {
    const Row& row = rows[static_cast<std::size_t>(f)];
    if (row.distorted && row.reasons.find("shape") != std::string::npos) ++flagged_bad;
  }
  EXPECT_EQ(flagged_bad, 20);
  EXPECT_LE(alarms_before, 9) << "3 % of 300 clean frames";  // nominal rate 2 %
  const auto summary = read_json("out/summary.json");
  EXPECT_EQ(summary["frames"], 400);
  EXPECT_EQ(summary["body"], "Probe");
}

TEST_F(DetectCli, AToolFileIsTheSameBodyAsTheBodyFile) {
  // The probe of kBody3 as a tool file (positions only: orientations unknown).
  write("probe.toml", R"(format = "hybridtrack-tool"
version = 1
name = "Probe"
[[sensors]]
name = "s1"
channel = 1
T_tool_sensor = { position_mm = [0, 0, 0] }
[[sensors]]
name = "s2"
channel = 2
T_tool_sensor = { position_mm = [80, 0, 0] }
[[sensors]]
name = "s3"
channel = 3
T_tool_sensor = { position_mm = [30, 60, 0] }
)");
  write("probe.json", kBody3);
  write("rec.csv", probe_recording(400, 300, 320));
  auto r = run(fmt::format("detect --in {} --body {} --out {}", path("rec.csv"), path("probe.json"), path("json")));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  r = run(fmt::format("detect --in {} --body {} --out {}", path("rec.csv"), path("probe.toml"), path("toml")));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(read("json/detections.csv"), read("toml/detections.csv"));
  EXPECT_EQ(read_json("toml/summary.json")["body"], "Probe");
  // A tool with one EM sensor is no body to check.
  write("one.toml", "format = \"hybridtrack-tool\"\nversion = 1\nname = \"Pen\"\n[[sensors]]\nname = \"s1\"\nchannel = 1\n");
  r = run(fmt::format("detect --in {} --body {} --out {}", path("rec.csv"), path("one.toml"), path("one")));
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("tool 'Pen' has 1 EM sensors; the detectors need at least 2"), std::string::npos) << r.output;
}

TEST_F(DetectCli, PairDistanceAloneMissesThePushThatShapeSees) {
  // The paper's eq. 4 on s1-s2 cannot see s3 move: the reason the shape check exists.
  write("probe.json", kBody3);
  write("rec.csv", probe_recording(200, 100, 120));
  const auto r = run(fmt::format("detect --in {} --body {} --detectors pair-distance --out {}", path("rec.csv"),
                                 path("probe.json"), path("out")));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  int flagged = 0;
  for (const Row& row : read_detections(path("out/detections.csv"))) {
    if (row.t >= 100 / 40.0 && row.t < 120 / 40.0 && row.distorted) ++flagged;
  }
  EXPECT_LE(flagged, 2);
}

TEST_F(DetectCli, DistanceOnlyBodyFiresWhenTheDistanceChanges) {
  write("pair.json", R"({"name": "Plate", "sensors": ["a", "b"], "pair_distance_mm": 103.0})");
  std::string csv = "t,sensor,x,y,z\n";
  for (int f = 0; f < 100; ++f) {
    const double stretch = (f >= 50 && f < 60) ? 3.0 : 0.0;
    csv += fmt::format("{:.3f},a,0,0,-300\n{:.3f},b,{:.3f},0,-300\n", f * 0.025, f * 0.025, 103.0 + stretch);
  }
  write("rec.csv", csv);
  const auto r = run(fmt::format("detect --in {} --body {} --detectors pair-distance --out {}", path("rec.csv"),
                                 path("pair.json"), path("out")));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto rows = read_detections(path("out/detections.csv"));
  ASSERT_EQ(rows.size(), 100u);
  for (std::size_t f = 0; f < rows.size(); ++f) {
    EXPECT_EQ(rows[f].distorted, f >= 50 && f < 60) << "frame " << f;
  }
  EXPECT_NE(read("out/detections.csv").find("3.00000"), std::string::npos) << "statistic_mm is Delta_det";
}

TEST_F(DetectCli, DeviceQualityUsesTheGivenThreshold) {
  write("probe.json", kBody3);
  write("rec.csv", probe_recording(200, 150, 160, true));
  const auto r = run(fmt::format("detect --in {} --body {} --detectors device-quality --quality-threshold 0.5 --out {}",
                                 path("rec.csv"), path("probe.json"), path("out")));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto rows = read_detections(path("out/detections.csv"));
  ASSERT_EQ(rows.size(), 200u);
  for (std::size_t f = 0; f < rows.size(); ++f) EXPECT_EQ(rows[f].distorted, f >= 150 && f < 160) << "frame " << f;
}

TEST_F(DetectCli, BadInputIsRefusedNamingTheValue) {
  write("probe.json", kBody3);
  write("rec.csv", probe_recording(10, 0, 0));
  write("two.json", R"({"sensors": [{"name": "s1", "position_mm": [0,0,0]}, {"name": "s9", "position_mm": [1,0,0]}]})");
  auto r = run(fmt::format("detect --in {} --out {}", path("rec.csv"), path("out")));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("--body"), std::string::npos) << r.output;
  r = run(fmt::format("detect --in {} --body {} --out {}", path("rec.csv"), path("two.json"), path("out")));
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("'s9'"), std::string::npos) << r.output;
  r = run(fmt::format("detect --in {} --body {} --detectors optical-cross-check --out {}", path("rec.csv"),
                      path("probe.json"), path("out")));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  r = run(fmt::format("detect --in {} --body {} --detectors magic --out {}", path("rec.csv"), path("probe.json"),
                      path("out")));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("magic"), std::string::npos) << r.output;
  r = run(fmt::format("detect --scenario paper-lab --in {} --body {} --out {}", path("rec.csv"), path("probe.json"),
                      path("out")));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  r = run(fmt::format("detect --in {} --body {} --out {}", path("missing.csv"), path("probe.json"), path("out")));
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("missing.csv"), std::string::npos) << r.output;
  EXPECT_FALSE(std::filesystem::exists(path("out/detections.csv")));
}

/// The real NDI Aurora recording (../shared/realdata/andrewraz_ndi, MIT): sensors a and d
/// lie still, so a body made of them must stay quiet, and a fault injected into d must fire.
TEST_F(DetectCli, RealAuroraRecordingStaysQuietAndInjectedFaultsFire) {
  const std::filesystem::path file =
      std::filesystem::path(HYBRIDTRACK_REALDATA_DIR) / "andrewraz_ndi" / "NDIdata_snakeravenTest_2_2_21.csv";
  if (!std::filesystem::exists(file)) GTEST_SKIP() << file << " not present";
  std::ifstream in(file);
  std::string line;
  while (std::getline(in, line) && line.rfind("Sample:", 0) != 0) {
  }  // the date lines, up to the header
  std::string csv = "t,sensor,x,y,z,qw,qx,qy,qz\n";
  int frames = 0, injected = 0;
  std::vector<double> distances;
  while (std::getline(in, line)) {
    std::vector<double> v;
    std::stringstream ss(line);
    std::string cell;
    while (std::getline(ss, cell, ',')) {
      if (cell.find_first_not_of(" \r") == std::string::npos) continue;
      v.push_back(std::stod(cell));
    }
    if (v.size() < 33) continue;
    const double t = v[1] * 3600 + v[2] * 60 + v[3] + v[4] / 1000.0;
    const double* a = &v[5];
    const double* d = &v[26];
    if (a[3] == 0.0 || d[3] == 0.0) continue;  // the device reports zeros for a sensor it did not see
    Eigen::Vector3d pd(d[0], d[1], d[2]);
    const Eigen::Vector3d pa(a[0], a[1], a[2]);
    distances.push_back((pd - pa).norm());
    const bool fault = frames >= 100 && frames < 110;
    if (fault) {
      pd += 2.0 * (pd - pa).normalized();  // 2 mm along the pair: what eq. 4 can see
      ++injected;
    }
    csv += fmt::format("{:.3f},a,{},{},{},{},{},{},{}\n", t, a[0], a[1], a[2], a[3], a[4], a[5], a[6]);
    csv += fmt::format("{:.3f},d,{},{},{},{},{},{},{}\n", t, pd.x(), pd.y(), pd.z(), d[3], d[4], d[5], d[6]);
    ++frames;
  }
  ASSERT_GT(frames, 120);
  double d0 = 0.0;
  for (int i = 0; i < 50; ++i) d0 += distances[static_cast<std::size_t>(i)] / 50.0;
  write("rec.csv", csv);
  write("body.json", fmt::format(R"({{"name": "AD", "sensors": ["a", "d"], "pair_distance_mm": {:.4f}}})", d0));
  const auto r = run(fmt::format("detect --in {} --body {} --detectors pair-distance --out {}", path("rec.csv"),
                                 path("body.json"), path("out")));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto rows = read_detections(path("out/detections.csv"));
  ASSERT_EQ(rows.size(), static_cast<std::size_t>(frames));
  int clean_alarms = 0, fault_hits = 0;
  for (int f = 0; f < frames; ++f) {
    const bool fault = f >= 100 && f < 110;
    if (rows[static_cast<std::size_t>(f)].distorted) (fault ? fault_hits : clean_alarms)++;
  }
  std::printf("[ measured ] Aurora a-d pair: %d alarms in %d clean frames, %d of %d injected faults\n", clean_alarms,
              frames - injected, fault_hits, injected);
  EXPECT_EQ(fault_hits, injected);
  EXPECT_LE(clean_alarms, 2) << "of " << frames - injected << " real frames";
}

}  // namespace

namespace {

class DetectScenarioCli : public Cli {};

TEST_F(DetectScenarioCli, FixedThresholdsReproduceThePapersRuleEndToEnd) {
  // A short paper-lab run: calibrated on the grid phase only, evaluated for 10 s.
  const auto r =
      run(fmt::format("detect --scenario paper-lab --calibrate-until 252 --to 10 --threshold 1.0 --detectors "
                      "pair-distance,optical-cross-check --quiet --out {}",
                      path("out")));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto report = read_json("out/report.json");
  EXPECT_EQ(report["thresholds"]["mode"], "fixed");
  EXPECT_EQ(report["calibration"]["calibrated_until_s"], 252.0);
  ASSERT_EQ(report["bodies"].size(), 2u);  // the stylus and the plate
  EXPECT_EQ(report["bodies"][1]["name"], "Plate");
  EXPECT_EQ(report["bodies"][1]["detectors"], nlohmann::json::parse(R"(["pair-distance", "optical-cross-check"])"));
  auto table = hybridtrack::io::CsvTable::read(path("out/detections.csv"));
  ASSERT_TRUE(table) << table.error().message;
  const std::size_t c = *table->column("optical-cross-check_threshold");
  std::size_t judged = 0;
  for (std::size_t i = 0; i < table->row_count(); ++i) {
    if (table->cell(i, c).empty()) continue;
    EXPECT_EQ(*table->number(i, c), 1.0) << "line " << table->line_of(i);
    ++judged;
  }
  EXPECT_GT(judged, 1000u);
  EXPECT_TRUE(std::filesystem::exists(path("out/calibration.json")));
  EXPECT_TRUE(std::filesystem::exists(path("out/roc.csv")));
  EXPECT_NE(read("out/report.md").find("## Targets"), std::string::npos);
}

TEST_F(DetectScenarioCli, BadScenarioInputIsRefusedNamingTheValue) {
  auto r = run(fmt::format("detect --scenario no-such-scene --out {}", path("out")));
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("no-such-scene"), std::string::npos) << r.output;
  r = run(fmt::format("detect --scenario paper-lab --calibrate-until 0.5 --out {}", path("out")));
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("calibration run of 0.50 s is too short"), std::string::npos) << r.output;
  r = run(fmt::format("detect --scenario paper-lab --false-alarm-rate 0.9 --out {}", path("out")));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  r = run(fmt::format("detect --scenario paper-lab --cross-check-smoothing 0 --out {}", path("out")));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  r = run(fmt::format("detect --out {}", path("out")));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("exactly one of --scenario and --in"), std::string::npos) << r.output;
}

}  // namespace
