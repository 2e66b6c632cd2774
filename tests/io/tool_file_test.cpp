#include "hybridtrack/io/tool_file.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "temp_dir.hpp"

namespace hybridtrack::io {
namespace {

using ::testing::HasSubstr;
using ::testing::StartsWith;

constexpr const char* kStylusToolText = R"(format = "hybridtrack-tool"
version = 1
name = "Stylus"

[optical]
channel = 1
rom = "stylus.rom"
markers_mm = [[0, 0, 0], [0, 50, 0], [40, 90, 0]]

[[sensors]]
name = "tip"
channel = 2
T_tool_sensor = { position_mm = [0, 0, -120], rotation_deg = [0, 0, 90] }
measured = true
provenance = "handeye"

[[sensors]]
name = "shaft"
channel = 3
dof = 5
T_tool_sensor = { position_mm = [0, 0, -60], quaternion = [1, 0, 0, 0] }

[tip]
position_mm = [0, 0, -160.5]

[limits]
error_limit_mm = 1.5
)";

/// The error of parsing `text` as "stylus.toml" (fails the test if it parses).
std::string tool_error_of(const std::string& text) {
  const Result<ToolDefinition> tool = parse_tool_file(text, "stylus.toml");
  EXPECT_FALSE(tool) << text;
  if (tool) return {};
  EXPECT_THAT(tool.error().message, StartsWith("stylus.toml: "));
  return tool.error().message;
}

/// kStylusToolText with `from` replaced by `to` (which must occur).
std::string stylus_with(const std::string& from, const std::string& to) {
  std::string text = kStylusToolText;
  const std::size_t at = text.find(from);
  EXPECT_NE(at, std::string::npos) << from;
  if (at != std::string::npos) text.replace(at, from.size(), to);
  return text;
}

TEST(ToolFile, ReadsEveryFieldWithRomRelativeToTheFile) {
  auto tool = parse_tool_file(kStylusToolText, "stylus.toml", "/data/tools");
  ASSERT_TRUE(tool) << tool.error().message;
  EXPECT_EQ(tool->name, "Stylus");
  ASSERT_TRUE(tool->optical);
  EXPECT_EQ(tool->optical->channel, 1u);
  EXPECT_EQ(tool->optical->rom_file, "/data/tools/stylus.rom");
  ASSERT_EQ(tool->optical->markers_mm.size(), 3u);
  EXPECT_EQ(tool->optical->markers_mm[2], Eigen::Vector3d(40, 90, 0));
  ASSERT_EQ(tool->sensors.size(), 2u);
  const ToolSensor& tip = tool->sensors[0];
  EXPECT_EQ(tip.name, "tip");
  EXPECT_EQ(tip.channel, 2u);
  EXPECT_EQ(tip.dof, 6);
  EXPECT_TRUE(tip.measured);
  EXPECT_EQ(tip.provenance, "handeye");
  EXPECT_EQ(tip.T_tool_sensor.translation(), Eigen::Vector3d(0, 0, -120));
  // rotation_deg is a rotation vector: 90 deg about z maps x onto y.
  EXPECT_LT((tip.T_tool_sensor.rotation() * Eigen::Vector3d::UnitX() - Eigen::Vector3d::UnitY()).norm(), 1e-12);
  EXPECT_EQ(tool->sensors[1].dof, 5);
  EXPECT_FALSE(tool->sensors[1].measured);
  ASSERT_TRUE(tool->p_tip_in_tool_mm);
  EXPECT_EQ(*tool->p_tip_in_tool_mm, Eigen::Vector3d(0, 0, -160.5));
  EXPECT_EQ(tool->limits.error_limit_mm, 1.5);
}

TEST(ToolFile, WriteThenReadGivesTheSameTool) {
  auto tool = parse_tool_file(kStylusToolText, "stylus.toml");
  ASSERT_TRUE(tool) << tool.error().message;
  // An awkward rotation and values with many digits.
  tool->sensors[0].T_tool_sensor =
      *Pose::from_rotation_vector(Eigen::Vector3d(0.3, -1.1, 2.7), Eigen::Vector3d(1.0 / 3.0, -2e-7, 123.456789012345));
  tool->sensors[0].provenance = "handeye \"robust\"\tC:\\tools";
  tool->name = "Needle Ünïcode";
  const testing::TempDir dir;
  const std::filesystem::path path = dir.path() / "needle.toml";
  ASSERT_TRUE(write_tool_file(path, *tool));
  auto back = read_tool_file(path);
  ASSERT_TRUE(back) << back.error().message;
  EXPECT_EQ(back->name, tool->name);
  EXPECT_EQ(back->optical->rom_file, (dir.path() / "stylus.rom").lexically_normal().string());
  EXPECT_EQ(back->sensors[0].provenance, tool->sensors[0].provenance);
  EXPECT_LT(translation_distance_mm(back->sensors[0].T_tool_sensor, tool->sensors[0].T_tool_sensor), 1e-12);
  EXPECT_LT(rotation_distance_rad(back->sensors[0].T_tool_sensor, tool->sensors[0].T_tool_sensor), 1e-12);
  EXPECT_EQ(back->sensors[1].dof, 5);
  EXPECT_EQ(back->p_tip_in_tool_mm, tool->p_tip_in_tool_mm);
  EXPECT_EQ(back->limits.error_limit_mm, tool->limits.error_limit_mm);
}

TEST(ToolFile, AToolWithOnlyAnEmSensorNeedsNoOpticalPart) {
  auto tool = parse_tool_file(R"(format = "hybridtrack-tool"
version = 1
name = "Catheter"
[[sensors]]
name = "tip"
channel = 4
)",
                              "catheter.toml");
  ASSERT_TRUE(tool) << tool.error().message;
  EXPECT_FALSE(tool->has_optical());
  EXPECT_TRUE(tool->sensors[0].T_tool_sensor.translation().isZero());
}

TEST(ToolFile, APositionWithoutRotationLeavesTheOrientationUnknownAndRoundTrips) {
  auto tool = parse_tool_file(R"(format = "hybridtrack-tool"
version = 1
name = "Plate"
[[sensors]]
name = "s1"
channel = 1
T_tool_sensor = { position_mm = [-20, 0, -5] }
[[sensors]]
name = "s2"
channel = 2
T_tool_sensor = { position_mm = [83, 0, -5], rotation_deg = [0, 0, 0] }
)",
                              "plate.toml");
  ASSERT_TRUE(tool) << tool.error().message;
  EXPECT_FALSE(tool->sensors[0].orientation_known);
  EXPECT_TRUE(tool->sensors[1].orientation_known);
  const testing::TempDir dir;
  ASSERT_TRUE(write_tool_file(dir.path() / "plate.toml", *tool));
  auto back = read_tool_file(dir.path() / "plate.toml");
  ASSERT_TRUE(back) << back.error().message;
  EXPECT_FALSE(back->sensors[0].orientation_known);
  EXPECT_TRUE(back->sensors[1].orientation_known);
  EXPECT_EQ(back->sensors[0].T_tool_sensor.translation(), Eigen::Vector3d(-20, 0, -5));
}

TEST(ToolFile, ErrorsNameTheLineAndTheKey) {
  EXPECT_THAT(tool_error_of(stylus_with("channel = 2", "chanel = 2")),
              HasSubstr("line 12: sensors[0].chanel: unknown key"));
  EXPECT_THAT(tool_error_of(stylus_with("channel = 2", "channel = -1")),
              HasSubstr("sensors[0].channel: must be from 0 to 4096, got -1"));
  EXPECT_THAT(tool_error_of(stylus_with("channel = 3", "channel = 2")), HasSubstr("channel 2 is used by two sensors"));
  EXPECT_THAT(tool_error_of(stylus_with("name = \"shaft\"", "name = \"tip\"")),
              HasSubstr("sensor name \"tip\" is used twice"));
  EXPECT_THAT(tool_error_of(stylus_with("dof = 5", "dof = 3")), HasSubstr("sensors[1].dof: must be from 5 to 6, got 3"));
  EXPECT_THAT(tool_error_of(stylus_with("quaternion = [1, 0, 0, 0]", "quaternion = [1, 0, 0, 0.5]")),
              HasSubstr("sensors[1].T_tool_sensor.quaternion: must be a unit quaternion"));
  EXPECT_THAT(tool_error_of(stylus_with("position_mm = [0, 0, -160.5]", "position_mm = [0, 0]")),
              HasSubstr("tip.position_mm: expected an array of 3 numbers"));
  EXPECT_THAT(tool_error_of(stylus_with("error_limit_mm = 1.5", "error_limit_mm = -1")),
              HasSubstr("limits.error_limit_mm: must be > 0, got -1"));
  EXPECT_THAT(tool_error_of(stylus_with("version = 1", "version = 2")), HasSubstr("version: must be 1"));
  EXPECT_THAT(tool_error_of(stylus_with("hybridtrack-tool", "hybridtrack-calibration")), HasSubstr("format: must be"));
  EXPECT_THAT(tool_error_of(stylus_with("name = \"Stylus\"\n", "")), HasSubstr("missing key \"name\""));
  EXPECT_THAT(tool_error_of(stylus_with("[[sensors]]\nname = \"tip\"", "[[sensors]]\nname = \"tip\"\n[[sensors")),
              HasSubstr("line "));
  EXPECT_THAT(tool_error_of("format = \"hybridtrack-tool\"\nversion = 1\nname = \"Empty\"\n"),
              HasSubstr("neither [optical] nor [[sensors]]"));
}

TEST(ToolFile, AMissingFileIsNamed) {
  auto tool = read_tool_file("/nonexistent/stylus.toml");
  ASSERT_FALSE(tool);
  EXPECT_EQ(tool.error().code, ErrorCode::NotFound);
  EXPECT_THAT(tool.error().message, HasSubstr("/nonexistent/stylus.toml: no such tool file"));
}

TEST(ToolSet, ChannelsAndNamesAreUniqueAcrossTools) {
  ToolDefinition a;
  a.name = "A";
  a.optical = ToolOpticalPart{};
  ToolSensor sensor;
  sensor.name = "s";
  sensor.channel = 2;
  a.sensors.push_back(sensor);
  ToolDefinition b = a;
  b.name = "B";
  b.optical->channel = 2;
  b.sensors[0].channel = 3;
  EXPECT_TRUE(validate_tool_set({a, b}));
  ToolDefinition c = b;
  c.name = "A";
  EXPECT_THAT(validate_tool_set({a, c}).error().message, HasSubstr("tool name 'A' is used by two tools"));
  c = b;
  c.optical->channel = 1;
  EXPECT_THAT(validate_tool_set({a, c}).error().message, HasSubstr("optical channel 1 is used by another tool"));
  c = b;
  c.sensors[0].channel = 2;
  EXPECT_THAT(validate_tool_set({a, c}).error().message, HasSubstr("EM channel 2 (sensor 's')"));
}

}  // namespace
}  // namespace hybridtrack::io
