#include "hybridtrack/io/body_file.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <string>
#include <vector>

#include "temp_dir.hpp"

namespace hybridtrack::io {
namespace {

using ::testing::HasSubstr;

/// The error message of parsing `text` as "plate.json" (fails the test if it parses).
std::string error_of(const std::string& text) {
  auto body = parse_body_json(text, "plate.json");
  EXPECT_FALSE(body) << text;
  if (body) return {};
  EXPECT_EQ(body.error().code, ErrorCode::Parse) << body.error().message;
  EXPECT_THAT(body.error().message, HasSubstr("body file plate.json: "));
  return body.error().message;
}

// --- known answers ------------------------------------------------------------------------

/// The sensors' names, in file order.
std::vector<std::string> names(const ToolDefinition& body) {
  std::vector<std::string> out;
  for (const ToolSensor& s : body.sensors) out.push_back(s.name);
  return out;
}

TEST(BodyFile, FullLayoutWithOrientations) {
  auto body = parse_body_json(R"({ "name": "Plate", "sensors": [
      {"name": "s1", "position_mm": [-20, 0, -5], "orientation": [1, 0, 0, 0]},
      {"name": "s2", "position_mm": [83, 0.5, -5], "orientation": [0.7071, 0, 0, 0.7071]},
      {"name": "s3", "position_mm": [0, 40, 0], "orientation": [0, 1, 0, 0]} ] })",
                              "plate.json");
  ASSERT_TRUE(body) << body.error().message;
  EXPECT_EQ(body->name, "Plate");
  EXPECT_FALSE(body->has_optical());
  EXPECT_EQ(names(*body), (std::vector<std::string>{"s1", "s2", "s3"}));
  ASSERT_EQ(body->sensors.size(), 3u);
  EXPECT_EQ(body->sensors[0].T_tool_sensor.translation(), Eigen::Vector3d(-20, 0, -5));
  EXPECT_EQ(body->sensors[1].T_tool_sensor.translation(), Eigen::Vector3d(83, 0.5, -5));
  EXPECT_EQ(body->sensors[2].T_tool_sensor.translation(), Eigen::Vector3d(0, 40, 0));
  EXPECT_EQ(em_channels(*body), (std::vector<std::uint32_t>{1, 2, 3}));
  for (const ToolSensor& sensor : body->sensors) EXPECT_TRUE(sensor.orientation_known) << sensor.name;
  EXPECT_LT(body->sensors[0].T_tool_sensor.rotation().angularDistance(Eigen::Quaterniond::Identity()), 1e-12);
  // 0.7071 has 4 decimals: within the text tolerance, and normalised on reading.
  const Eigen::Quaterniond q1 = body->sensors[1].T_tool_sensor.rotation();
  EXPECT_LT(q1.angularDistance(Eigen::Quaterniond(Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitZ()))), 1e-12);
  EXPECT_NEAR(q1.norm(), 1.0, 1e-15);
  // Scalar first: (w, x, y, z) = (0, 1, 0, 0) is a half turn about x.
  EXPECT_LT(body->sensors[2].T_tool_sensor.rotation().angularDistance(
                Eigen::Quaterniond(Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX()))),
            1e-12);
  EXPECT_TRUE(validate(*body)) << validate(*body).error().message;
}

TEST(BodyFile, PositionsOnlyAndTheDefaultName) {
  auto body = parse_body_json(R"({"sensors": [{"name": "a", "position_mm": [0, 0, 0]},
                                              {"position_mm": [1.5, 2, 3], "name": "b"}]})",
                              "plate.json");
  ASSERT_TRUE(body) << body.error().message;
  EXPECT_EQ(body->name, "body");
  EXPECT_EQ(names(*body), (std::vector<std::string>{"a", "b"}));
  ASSERT_EQ(body->sensors.size(), 2u);
  EXPECT_EQ(body->sensors[1].T_tool_sensor.translation(), Eigen::Vector3d(1.5, 2, 3));
  for (const ToolSensor& sensor : body->sensors) EXPECT_FALSE(sensor.orientation_known) << sensor.name;
}

TEST(BodyFile, DistanceOnlyBodyLiesOnTheXAxis) {
  auto body =
      parse_body_json(R"({ "name": "Plate", "sensors": ["s1", "s2"], "pair_distance_mm": 103.0 })", "plate.json");
  ASSERT_TRUE(body) << body.error().message;
  EXPECT_EQ(body->name, "Plate");
  EXPECT_EQ(names(*body), (std::vector<std::string>{"s1", "s2"}));
  ASSERT_EQ(body->sensors.size(), 2u);
  EXPECT_EQ(body->sensors[0].T_tool_sensor.translation(), Eigen::Vector3d(0, 0, 0));
  EXPECT_EQ(body->sensors[1].T_tool_sensor.translation(), Eigen::Vector3d(103, 0, 0));
  for (const ToolSensor& sensor : body->sensors) EXPECT_FALSE(sensor.orientation_known) << sensor.name;
}

TEST(BodyFile, ReadsAFileAndNamesItInErrors) {
  testing::TempDir dir;
  const auto path = dir / "stylus.json";
  {
    std::ofstream out(path);
    out << R"({"name": "Stylus", "sensors": ["tip", "tail"], "pair_distance_mm": 120})"
        << "\n";
  }
  auto body = read_body_file(path);
  ASSERT_TRUE(body) << body.error().message;
  EXPECT_EQ(body->name, "Stylus");
  EXPECT_EQ(body->sensors[1].T_tool_sensor.translation(), Eigen::Vector3d(120, 0, 0));
  {
    std::ofstream out(path);
    out << R"({"sensors": ["tip"], "pair_distance_mm": 120})";
  }
  auto bad = read_body_file(path);
  ASSERT_FALSE(bad);
  EXPECT_THAT(bad.error().message, HasSubstr("body file " + path.string() + ": "));
  auto missing = read_body_file(dir / "absent.json");
  ASSERT_FALSE(missing);
  EXPECT_EQ(missing.error().code, ErrorCode::Io);
  EXPECT_THAT(missing.error().message, HasSubstr("absent.json"));
}

// --- errors -------------------------------------------------------------------------------

TEST(BodyFile, MissingPositionNamesTheSensor) {
  const std::string m = error_of(R"({"sensors": [{"name": "s1", "position_mm": [0, 0, 0]}, {"name": "s2"}]})");
  EXPECT_THAT(m, HasSubstr("sensors[1].position_mm: missing"));
  EXPECT_THAT(m, HasSubstr("\"s2\""));
  const std::string short_position =
      error_of(R"({"sensors": [{"name": "s1", "position_mm": [0, 0]}, {"name": "s2", "position_mm": [1, 0, 0]}]})");
  EXPECT_THAT(short_position, HasSubstr("sensors[0].position_mm: expected an array of 3 numbers, got [0,0]"));
  const std::string text_position = error_of(
      R"({"sensors": [{"name": "s1", "position_mm": [0, "1", 0]}, {"name": "s2", "position_mm": [1, 0, 0]}]})");
  EXPECT_THAT(text_position, HasSubstr("sensors[0].position_mm[1]: expected a number, got \"1\""));
}

TEST(BodyFile, DuplicateSensorNameIsNamed) {
  const std::string m = error_of(R"({"sensors": [{"name": "s1", "position_mm": [0, 0, 0]},
                                                 {"name": "s2", "position_mm": [1, 0, 0]},
                                                 {"name": "s1", "position_mm": [0, 1, 0]}]})");
  EXPECT_THAT(m, HasSubstr("sensors[2]: name \"s1\" is used twice (also sensors[0])"));
  const std::string pair = error_of(R"({"sensors": ["a", "a"], "pair_distance_mm": 10})");
  EXPECT_THAT(pair, HasSubstr("sensors[1]: name \"a\" is used twice"));
  const std::string empty = error_of(R"({"sensors": ["a", ""], "pair_distance_mm": 10})");
  EXPECT_THAT(empty, HasSubstr("sensors[1]: is empty"));
}

TEST(BodyFile, UnknownKeyIsNamed) {
  const std::string m = error_of(R"({"name": "Plate", "sensors": ["s1", "s2"], "pair_distance": 103})");
  EXPECT_THAT(m, HasSubstr("unknown key \"pair_distance\""));
  EXPECT_THAT(m, HasSubstr("pair_distance_mm"));  // the known keys are listed
  const std::string in_sensor = error_of(R"({"sensors": [{"name": "s1", "position_mm": [0, 0, 0]},
                                                         {"name": "s2", "position_mm": [1, 0, 0], "orientaton": [1, 0, 0, 0]}]})");
  EXPECT_THAT(in_sensor, HasSubstr("sensors[1]: unknown key \"orientaton\""));
}

TEST(BodyFile, OneSensorIsTooFew) {
  const std::string m = error_of(R"({"sensors": [{"name": "s1", "position_mm": [0, 0, 0]}]})");
  EXPECT_THAT(m, HasSubstr("at least 2 sensors, got 1"));
  EXPECT_THAT(error_of(R"({"sensors": ["s1"], "pair_distance_mm": 10})"), HasSubstr("at least 2 sensors, got 1"));
  EXPECT_THAT(error_of(R"({"sensors": []})"), HasSubstr("sensors: is empty"));
  EXPECT_THAT(error_of(R"({"name": "Plate"})"), HasSubstr("sensors: missing"));
  EXPECT_THAT(error_of(R"({"sensors": ["a", "b", "c"], "pair_distance_mm": 10})"),
              HasSubstr("exactly 2 sensors, got 3"));
}

TEST(BodyFile, BadPairDistanceIsNamed) {
  EXPECT_THAT(error_of(R"({"sensors": ["s1", "s2"], "pair_distance_mm": 0})"),
              HasSubstr("pair_distance_mm: 0 is not a finite distance > 0"));
  EXPECT_THAT(error_of(R"({"sensors": ["s1", "s2"], "pair_distance_mm": -103.5})"),
              HasSubstr("pair_distance_mm: -103.5 is not"));
  EXPECT_THAT(error_of(R"({"sensors": ["s1", "s2"], "pair_distance_mm": "103"})"),
              HasSubstr("pair_distance_mm: expected a number, got \"103\""));
  EXPECT_THAT(error_of(R"({"sensors": ["s1", "s2"]})"), HasSubstr("pair_distance_mm: missing"));
  EXPECT_THAT(
      error_of(R"({"sensors": [{"name": "s1", "position_mm": [0, 0, 0]}, {"name": "s2", "position_mm": [1, 0, 0]}],
                           "pair_distance_mm": 1})"),
      HasSubstr("pair_distance_mm: only used when sensors are given by name only"));
}

TEST(BodyFile, OrientationForSomeSensorsOnlyIsAnError) {
  const std::string m = error_of(R"({"sensors": [{"name": "s1", "position_mm": [0, 0, 0]},
                                                 {"name": "s2", "position_mm": [1, 0, 0], "orientation": [1, 0, 0, 0]}]})");
  EXPECT_THAT(m, HasSubstr("sensors[1] (\"s2\") has an orientation but sensors[0] (\"s1\") has none"));
}

TEST(BodyFile, NonUnitOrientationNamesTheSensorAndValues) {
  const std::string m = error_of(R"({"sensors": [{"name": "s1", "position_mm": [0, 0, 0], "orientation": [1, 0, 0, 0]},
                                                 {"name": "s2", "position_mm": [1, 0, 0], "orientation": [0.9, 0.1, 0, 0]}]})");
  EXPECT_THAT(m, HasSubstr("sensors[1].orientation: quaternion (0.9, 0.1, 0, 0) has norm"));
  EXPECT_THAT(error_of(R"({"sensors": [{"name": "s1", "position_mm": [0, 0, 0], "orientation": [1, 0, 0]},
                                       {"name": "s2", "position_mm": [1, 0, 0], "orientation": [1, 0, 0, 0]}]})"),
              HasSubstr("sensors[0].orientation: expected an array of 4 numbers"));
}

TEST(BodyFile, NotJsonIsNamed) {
  const std::string m = error_of(R"({"name": "Plate", "sensors": ["s1", "s2"],)");
  EXPECT_THAT(m, HasSubstr("is not valid JSON: parse error at line 1"));
  EXPECT_THAT(error_of("name = \"Plate\"\n"), HasSubstr("is not valid JSON"));
  EXPECT_THAT(error_of(""), HasSubstr("is not valid JSON"));
  EXPECT_THAT(error_of(R"({"sensors": ["s1", "s2"], "pair_distance_mm": 1e999})"),
              HasSubstr("is not valid JSON: number overflow parsing '1e999'"));
  EXPECT_THAT(error_of(R"(["s1", "s2"])"), HasSubstr("expected a JSON object at the top level, got array"));
  EXPECT_THAT(error_of(R"({"sensors": [5, 6]})"), HasSubstr("sensors[0]: expected a sensor object"));
}

}  // namespace
}  // namespace hybridtrack::io
