#include "hybridtrack/session/calibration_steps.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <random>

namespace hybridtrack::session {
namespace {

const Pose kT_opt_em = *Pose::from_rotation_vector(Eigen::Vector3d(0.1, -0.2, 0.3), Eigen::Vector3d(50, -20, 1400));
const Pose kX = *Pose::from_rotation_vector(Eigen::Vector3d(0.0, 0.4, -0.2), Eigen::Vector3d(5, -3, -120));

ToolDefinition stylus() {
  ToolDefinition t;
  t.name = "Stylus";
  t.optical = ToolOpticalPart{};
  t.optical->channel = 1;
  ToolSensor tip;
  tip.name = "tip";
  tip.channel = 1;
  t.sensors.push_back(tip);
  return t;
}

/// `n` dwells of the stylus over a 300 mm cube, turned up to 40 degrees: exact poses (no
/// noise), so hand-eye recovers X and the calibration is the registration alone.
std::vector<DwellRecord> dwells(std::size_t n) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::vector<DwellRecord> out;
  for (std::size_t i = 0; i < n; ++i) {
    DwellRecord r;
    r.dwell = i;
    r.tool = "Stylus";
    r.sensor = "tip";
    const Pose T_em_sensor = *Pose::from_rotation_vector(0.7 * Eigen::Vector3d(u(rng), u(rng), u(rng)),
                                                         Eigen::Vector3d(150 * u(rng), 150 * u(rng), -300 + 150 * u(rng)));
    r.T_em_sensor = T_em_sensor;
    r.T_opt_tool = kT_opt_em * T_em_sensor * kX.inverse();
    r.range_mm = T_em_sensor.translation().norm();
    out.push_back(r);
  }
  return out;
}

TEST(CalibrationSteps, HandEyeRecoversTheSensorPoseAndMarksItMeasured) {
  const ToolSensorCalibration c = calibrate_tool_sensors({stylus()}, dwells(30), "test");
  ASSERT_TRUE(c.usable());
  EXPECT_EQ(c.calibrated_tools, (std::vector<std::string>{"Stylus"}));
  ASSERT_EQ(c.sensors.size(), 1u);
  EXPECT_EQ(c.sensors[0].dwells, 30u);
  EXPECT_LT(c.sensors[0].position_residual_rms_mm, 1e-6);
  const ToolSensor& tip = c.tools[0].sensors[0];
  EXPECT_TRUE(tip.measured);
  EXPECT_THAT(tip.provenance, ::testing::StartsWith("test: hand-eye over 30 dwells"));
  EXPECT_LT(translation_distance_mm(tip.T_tool_sensor, kX), 1e-6);
  EXPECT_LT(rotation_distance_deg(tip.T_tool_sensor, kX), 1e-6);
}

TEST(CalibrationSteps, TooFewDwellsAndFiveDofSensorsAreProblemsNotErrors) {
  ToolDefinition five = stylus();
  five.sensors[0].dof = 5;
  const ToolSensorCalibration a = calibrate_tool_sensors({five}, dwells(30), "test");
  EXPECT_FALSE(a.usable());
  ASSERT_EQ(a.problems.size(), 1u);
  EXPECT_THAT(a.problems[0], ::testing::HasSubstr("Stylus/tip: 5-DOF sensors"));
  const ToolSensorCalibration b = calibrate_tool_sensors({stylus()}, dwells(2), "test");
  EXPECT_FALSE(b.usable());
  EXPECT_THAT(b.problems[0], ::testing::HasSubstr("2 dwells, hand-eye calibration needs at least 3"));
  EXPECT_FALSE(b.tools[0].sensors[0].measured);
}

TEST(CalibrationSteps, PairsPutTheSensorInTheOpticalFrameAndCellsHoldOutEachRegion) {
  const std::vector<DwellRecord> records = dwells(120);
  const ToolSensorCalibration c = calibrate_tool_sensors({stylus()}, records, "test");
  std::vector<std::size_t> record;
  const io::CalibrationPairs pairs = dwell_calibration_pairs(records, c, &record);
  ASSERT_EQ(pairs.size(), 120u);
  ASSERT_EQ(record.size(), 120u);
  for (std::size_t i = 0; i < pairs.size(); ++i) {
    EXPECT_LT((pairs.p_opt[i] - kT_opt_em * pairs.p_em[i]).norm(), 1e-6) << i;
    EXPECT_EQ(pairs.sensor[i], "Stylus/tip");
  }
  field::CalibrateOptions options;
  options.method = "poly";
  options.cv_block_mm = 150.0;
  options.support_cell_mm = 150.0;
  const std::vector<CellCheck> cells = held_out_cells(pairs, options, 150.0);
  ASSERT_GE(cells.size(), 3u);
  std::size_t members = 0;
  for (std::size_t k = 0; k < cells.size(); ++k) {
    members += cells[k].pairs;
    if (k > 0 && std::isfinite(cells[k].max_mm)) {
      EXPECT_LE(cells[k].max_mm, cells[k - 1].max_mm);  // weakest first
    }
    // Without distortion a held-out cell is predicted by the registration alone.
    if (cells[k].predicted > 0) {
      EXPECT_LT(cells[k].max_mm, 0.05) << k;
    }
  }
  EXPECT_EQ(members, pairs.size());
}

}  // namespace
}  // namespace hybridtrack::session
