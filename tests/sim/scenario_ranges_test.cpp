// The shipped scenarios must stay physical enough that the paper's own methods give the
// paper's own numbers (docs/simulator.md): a later change that breaks the world's
// calibration fails here. Each test runs a whole scenario through `write_simulation` and
// reads back the CSV files a user would get.
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>
#include <random>

#include <gtest/gtest.h>

#include "hybridtrack/io/csv_table.hpp"
#include "hybridtrack/registration/point_registration.hpp"
#include "hybridtrack/sim/scenarios.hpp"
#include "hybridtrack/sim/simulation_files.hpp"
#include "paper_lab_output.hpp"

namespace hybridtrack::sim {
namespace {

struct Stats {
  double mean = 0.0, sd = 0.0, min = 0.0, max = 0.0;
};

Stats stats(std::vector<double> v) {
  Stats s;
  for (const double x : v) s.mean += x / static_cast<double>(v.size());
  for (const double x : v) s.sd += (x - s.mean) * (x - s.mean) / static_cast<double>(v.size() - 1);
  s.sd = std::sqrt(s.sd);
  s.min = *std::min_element(v.begin(), v.end());
  s.max = *std::max_element(v.begin(), v.end());
  return s;
}

class ScenarioRun : public ::testing::Test {
 protected:
  static std::filesystem::path run(const std::string& name) {
    auto scene = load_scenario(name);
    EXPECT_TRUE(scene) << scene.error().message;
    auto world = SimulatedWorld::create(std::move(*scene));
    EXPECT_TRUE(world) << world.error().message;
    std::random_device rd;
    auto dir = std::filesystem::temp_directory_path() / ("hybridtrack-scenario-" + name + std::to_string(rd()));
    SimulationFileOptions options;
    options.out_dir = dir;
    auto summary = write_simulation(*world, options);
    EXPECT_TRUE(summary) << summary.error().message;
    return dir;
  }
};

TEST_F(ScenarioRun, PaperLabReproducesThePapersRanges) {
  auto output = testing::paper_lab_output();
  ASSERT_TRUE(output) << output.error().message;
  const std::filesystem::path dir = *output;
  auto pairs = io::CsvTable::read(dir / "pairs.csv");
  ASSERT_TRUE(pairs) << pairs.error().message;
  const std::size_t sensor_col = *pairs->column("sensor");
  const std::size_t dwell_col = *pairs->column("dwell");

  // Table 1, uncorrected: the 125 grid nodes, EM registered to the OTS by SVD (eq. 1).
  std::vector<Eigen::Vector3d> em, opt;
  std::map<std::string, Eigen::Vector3d> plate1, plate2;
  for (std::size_t r = 0; r < pairs->row_count(); ++r) {
    const std::string& sensor = pairs->cell(r, sensor_col);
    if (sensor == "stylus") {
      em.push_back(testing::csv_point(*pairs, r, "em_"));
      opt.push_back(testing::csv_point(*pairs, r, "opt_"));
    } else if (sensor == "plate.s1") {
      plate1[pairs->cell(r, dwell_col)] = testing::csv_point(*pairs, r, "em_");
    } else if (sensor == "plate.s2") {
      plate2[pairs->cell(r, dwell_col)] = testing::csv_point(*pairs, r, "em_");
    }
  }
  ASSERT_EQ(em.size(), 125u);
  auto reg = registration::register_points(em, opt);
  ASSERT_TRUE(reg);
  std::vector<double> euclid, dz;
  for (std::size_t i = 0; i < em.size(); ++i) {
    const Eigen::Vector3d d = reg->T_fixed_moving * em[i] - opt[i];
    euclid.push_back(d.norm());
  }
  const Stats t1 = stats(euclid);
  // Paper: 3.9 +- 0.9 mm. The mean must fall within the paper's mean +- its sd.
  EXPECT_GT(t1.mean, 3.0);
  EXPECT_LT(t1.mean, 4.8);
  EXPECT_GT(t1.sd, 0.5);
  EXPECT_LT(t1.sd, 2.5);

  // Table 3, uncorrected: the two plate sensors at 100 random poses (paper 102.7 +- 1.0 mm,
  // design 103 mm).
  std::vector<double> distance;
  for (const auto& [dwell, p1] : plate1) {
    if (plate2.count(dwell) != 0) distance.push_back((plate2[dwell] - p1).norm());
  }
  ASSERT_EQ(distance.size(), 100u);
  const Stats t3 = stats(distance);
  EXPECT_GT(t3.mean, 100.0);
  EXPECT_LT(t3.mean, 104.0);
  EXPECT_GT(t3.sd, 0.3);
  EXPECT_LT(t3.sd, 2.0);

  // The steel rod: plate sensor 1 with the rod at each of 100 poses against the plate's
  // reading without the rod (t = 456.5 - 459.5 s). The paper: errors of 1.5-15 mm for
  // surgical steel, 77 % of its cases beyond 1 mm.
  auto emcsv = io::CsvTable::read(dir / "em.csv");
  ASSERT_TRUE(emcsv);
  const std::size_t t_col = *emcsv->column("t");
  const std::size_t s_col = *emcsv->column("sensor");
  Eigen::Vector3d reference = Eigen::Vector3d::Zero();
  std::size_t n_ref = 0;
  std::vector<Eigen::Vector3d> sum(100, Eigen::Vector3d::Zero());
  std::vector<std::size_t> count(100, 0);
  for (std::size_t r = 0; r < emcsv->row_count(); ++r) {
    if (emcsv->cell(r, s_col) != "plate.s1") continue;
    const double t = *emcsv->number(r, t_col);
    if (t >= 456.5 && t <= 459.5) {
      reference += testing::csv_point(*emcsv, r, "");
      ++n_ref;
    }
    const double k = (t - 460.0) / 2.0;  // rod pose k: 1 s move, then dwell from 460 + 2k + 1
    const auto pose = static_cast<std::size_t>(std::floor(k));
    if (k >= 0.0 && pose < 100 && k - std::floor(k) > 0.55 && k - std::floor(k) < 0.95) {
      sum[pose] += testing::csv_point(*emcsv, r, "");
      ++count[pose];
    }
  }
  ASSERT_GT(n_ref, 100u);
  reference /= static_cast<double>(n_ref);
  std::vector<double> rod_error;
  for (std::size_t k = 0; k < 100; ++k) {
    ASSERT_GT(count[k], 10u);
    rod_error.push_back((sum[k] / static_cast<double>(count[k]) - reference).norm());
  }
  std::sort(rod_error.begin(), rod_error.end());
  const auto beyond_1mm = std::count_if(rod_error.begin(), rod_error.end(), [](double e) { return e > 1.0; });
  EXPECT_GT(beyond_1mm, 60);
  EXPECT_LT(beyond_1mm, 95);
  EXPECT_GT(rod_error[50], 1.5);   // median
  EXPECT_LT(rod_error[90], 15.0);  // 90th percentile
  // `dir` is shared with the other whole-scenario tests: left in place.
}

TEST_F(ScenarioRun, OrCaseOccludesAboutAThirdAndTiltsTheTable) {
  const auto dir = run("or-case");
  auto opt = io::CsvTable::read(dir / "optical.csv");
  ASSERT_TRUE(opt);
  const std::size_t tool_col = *opt->column("tool");
  const std::size_t status_col = *opt->column("status");
  const std::size_t t_col = *opt->column("t");
  std::size_t frames = 0, missing = 0, missing_before_navigation = 0;
  for (std::size_t r = 0; r < opt->row_count(); ++r) {
    if (opt->cell(r, tool_col) != "Stylus") continue;
    ++frames;
    if (opt->cell(r, status_col) != "OK") {
      ++missing;
      if (*opt->number(r, t_col) < 62.0) ++missing_before_navigation;
    }
  }
  const double share = static_cast<double>(missing) / static_cast<double>(frames);
  EXPECT_GT(share, 0.25);
  EXPECT_LT(share, 0.35);
  EXPECT_EQ(missing_before_navigation, 0u);  // the calibration sweep has a clear line of sight

  // The table tilt moves the emitter against the camera by 3 deg between 420 and 425 s.
  auto frames_csv = io::CsvTable::read(dir / "frames.csv");
  ASSERT_TRUE(frames_csv);
  const auto pose_at_row = [&](std::size_t r) {
    const auto& t = *frames_csv;
    return *Pose::from_quaternion(
        Eigen::Quaterniond(*t.number(r, 5), *t.number(r, 6), *t.number(r, 7), *t.number(r, 8)),
        testing::csv_point(t, r, ""), kTextRotationTolerance);
  };
  const Pose before = pose_at_row(4190);  // t = 419 s
  const Pose after = pose_at_row(4300);   // t = 430 s
  EXPECT_NEAR(rotation_distance_deg(before, after), 3.0, 0.01);
  EXPECT_LT(rotation_distance_deg(before, pose_at_row(100)), 1e-6);
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace hybridtrack::sim
