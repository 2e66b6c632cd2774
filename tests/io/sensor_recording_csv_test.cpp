#include "hybridtrack/io/sensor_recording_csv.hpp"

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

CsvTable recording_table(const std::string& text, const std::string& name = "rec.csv") {
  auto t = CsvTable::parse(text, name);
  EXPECT_TRUE(t) << t.error().message;
  return t ? *t : CsvTable();
}

/// The source lines of a frame's readings.
std::vector<std::size_t> lines_of(const SensorRecording& rec, const RecordedFrame& frame) {
  std::vector<std::size_t> out;
  for (const RecordedReading& r : rec.readings_of(frame)) out.push_back(r.line);
  return out;
}

// --- known answers ------------------------------------------------------------------------

TEST(SensorRecordingCsv, ConsecutiveRowsWithTheSameTimeFormOneFrame) {
  auto rec =
      sensor_recording_from_table(recording_table("t,sensor,x,y,z,note\n"
                                                  "0.0,s1,1,2,3,a\n"
                                                  "0.0,s2,4,5,6,b\n"
                                                  "# a comment\n"
                                                  "0.025,s2,7,8,9,c\n"
                                                  "0.025,s1,10,11,12,d\n"
                                                  "0.05,s3,13,14,15,e\n"));
  ASSERT_TRUE(rec) << rec.error().message;
  EXPECT_EQ(rec->sensor_names, (std::vector<std::string>{"s1", "s2", "s3"}));
  EXPECT_FALSE(rec->has_orientation);
  EXPECT_FALSE(rec->has_quality);
  ASSERT_EQ(rec->readings.size(), 5u);
  ASSERT_EQ(rec->frames.size(), 3u);
  EXPECT_EQ(rec->frames[0].t_s, 0.0);
  EXPECT_EQ(rec->frames[0].first, 0u);
  EXPECT_EQ(rec->frames[0].count, 2u);
  EXPECT_EQ(rec->frames[1].t_s, 0.025);
  EXPECT_EQ(rec->frames[1].first, 2u);
  EXPECT_EQ(rec->frames[1].count, 2u);
  EXPECT_EQ(rec->frames[2].t_s, 0.05);
  EXPECT_EQ(rec->frames[2].first, 4u);
  EXPECT_EQ(rec->frames[2].count, 1u);
  EXPECT_EQ(lines_of(*rec, rec->frames[1]), (std::vector<std::size_t>{5, 6}));
  // Sensor indices follow first appearance, whatever the order within a frame.
  EXPECT_EQ(rec->readings[2].sensor, 1u);
  EXPECT_EQ(rec->readings[3].sensor, 0u);
  EXPECT_EQ(rec->readings[4].sensor, 2u);
  EXPECT_TRUE(rec->readings[3].valid);
  EXPECT_EQ(rec->readings[3].p_mm, Eigen::Vector3d(10, 11, 12));
  EXPECT_FALSE(rec->readings[3].has_orientation);
  EXPECT_TRUE(std::isnan(rec->readings[3].quality));
}

TEST(SensorRecordingCsv, TimesAreComparedAsNumbers) {
  // "0.10" and "0.1" are the same instant; a later equal time after another one starts a new frame.
  auto rec =
      sensor_recording_from_table(recording_table("sensor,t,x,y,z\ns1,0.10,1,2,3\ns2,0.1,1,2,3\ns1,1e-1,1,2,3\n"));
  ASSERT_FALSE(rec);  // s1 twice in the same frame
  auto ok = sensor_recording_from_table(recording_table("sensor,t,x,y,z\ns1,0.10,1,2,3\ns2,0.1,1,2,3\ns1,0.2,1,2,3\n"));
  ASSERT_TRUE(ok) << ok.error().message;
  ASSERT_EQ(ok->frames.size(), 2u);
  EXPECT_EQ(ok->frames[0].count, 2u);
}

TEST(SensorRecordingCsv, MissingReadingsAreKeptAsInvalid) {
  auto rec =
      sensor_recording_from_table(recording_table("t,sensor,x,y,z\n"
                                                  "0,s1,1,2,3\n"
                                                  "0,s2,,,\n"
                                                  "1,s1,nan,NaN,nan\n"
                                                  "1,s2,4,5,6\n"));
  ASSERT_TRUE(rec) << rec.error().message;
  ASSERT_EQ(rec->readings.size(), 4u);
  ASSERT_EQ(rec->frames.size(), 2u);
  EXPECT_TRUE(rec->readings[0].valid);
  EXPECT_FALSE(rec->readings[1].valid);
  EXPECT_EQ(rec->readings[1].sensor, 1u);
  EXPECT_EQ(rec->readings[1].line, 3u);
  EXPECT_FALSE(rec->readings[2].valid);
  EXPECT_EQ(rec->readings[2].sensor, 0u);
  EXPECT_TRUE(rec->readings[3].valid);
  EXPECT_EQ(rec->readings[3].p_mm, Eigen::Vector3d(4, 5, 6));
}

TEST(SensorRecordingCsv, OrientationAndQualityAreReadWhenTheirColumnsArePresent) {
  auto rec =
      sensor_recording_from_table(recording_table("t,sensor,x,y,z,qw,qx,qy,qz,quality\n"
                                                  "0,s1,1,2,3,0.7071,0,0,0.7071,0.12\n"
                                                  "0,s2,4,5,6,1,0,0,0,\n"
                                                  "1,s1,,,,,,,,0.9\n"
                                                  "1,s2,4,5,6,nan,nan,nan,nan,nan\n"));
  ASSERT_TRUE(rec) << rec.error().message;
  EXPECT_TRUE(rec->has_orientation);
  EXPECT_TRUE(rec->has_quality);
  ASSERT_EQ(rec->readings.size(), 4u);
  const RecordedReading& a = rec->readings[0];
  ASSERT_TRUE(a.has_orientation);
  EXPECT_LT(a.q.angularDistance(Eigen::Quaterniond(Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitZ()))), 1e-12);
  EXPECT_NEAR(a.q.norm(), 1.0, 1e-15);
  EXPECT_EQ(a.quality, 0.12);
  EXPECT_TRUE(rec->readings[1].has_orientation);
  EXPECT_TRUE(std::isnan(rec->readings[1].quality));  // empty cell: none
  EXPECT_FALSE(rec->readings[2].valid);               // no reading: no orientation either
  EXPECT_FALSE(rec->readings[2].has_orientation);
  EXPECT_EQ(rec->readings[2].quality, 0.9);
  EXPECT_TRUE(rec->readings[3].valid);  // a position without an orientation (e.g. a 5-DOF sensor)
  EXPECT_FALSE(rec->readings[3].has_orientation);
  EXPECT_TRUE(std::isnan(rec->readings[3].quality));
}

TEST(SensorRecordingCsv, ReadsAFileAndNamesItInErrors) {
  testing::TempDir dir;
  const auto path = dir / "aurora.csv";
  {
    std::ofstream out(path);
    out << "t,sensor,x,y,z,qw,qx,qy,qz,quality\r\n"
           "10.0,plate-a,-20.5,0.25,-150,1,0,0,0,0.05\r\n"
           "10.0,plate-b,82.5,0.25,-150,0,0,0,1,0.07\r\n"
           "10.04,plate-a,-20.4,0.3,-150.1,1,0,0,0,0.06\r\n";
  }
  auto rec = read_sensor_recording(path);
  ASSERT_TRUE(rec) << rec.error().message;
  EXPECT_EQ(rec->sensor_names, (std::vector<std::string>{"plate-a", "plate-b"}));
  ASSERT_EQ(rec->frames.size(), 2u);
  EXPECT_EQ(rec->frames[1].t_s, 10.04);
  EXPECT_EQ(rec->frames[1].count, 1u);
  EXPECT_EQ(rec->readings[1].p_mm, Eigen::Vector3d(82.5, 0.25, -150));
  EXPECT_LT(rec->readings[1].q.angularDistance(Eigen::Quaterniond(Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitZ()))),
            1e-12);
  EXPECT_EQ(rec->readings[2].quality, 0.06);

  {
    std::ofstream out(path);
    out << "t,sensor,x,y,z\n1,s1,1,2,3\n0.5,s1,1,2,3\n";
  }
  auto bad = read_sensor_recording(path);
  ASSERT_FALSE(bad);
  EXPECT_THAT(bad.error().message, HasSubstr(path.string() + ": line 3"));
  auto missing = read_sensor_recording(dir / "absent.csv");
  ASSERT_FALSE(missing);
  EXPECT_EQ(missing.error().code, ErrorCode::Io);
}

// --- errors -------------------------------------------------------------------------------

TEST(SensorRecordingCsv, DecreasingTimeNamesTheLineAndBothTimes) {
  auto rec = sensor_recording_from_table(recording_table("t,sensor,x,y,z\n0,s1,1,2,3\n0.5,s1,1,2,3\n0.25,s1,1,2,3\n"));
  ASSERT_FALSE(rec);
  EXPECT_EQ(rec.error().code, ErrorCode::Parse);
  EXPECT_THAT(rec.error().message, HasSubstr("rec.csv: line 4, column 't'"));
  EXPECT_THAT(rec.error().message, HasSubstr("0.25 s is earlier than 0.5 s on line 3"));
}

TEST(SensorRecordingCsv, SensorTwiceInAFrameNamesItAndTheLines) {
  auto rec = sensor_recording_from_table(recording_table("t,sensor,x,y,z\n0,s1,1,2,3\n0,s2,1,2,3\n0,s1,4,5,6\n"));
  ASSERT_FALSE(rec);
  EXPECT_EQ(rec.error().code, ErrorCode::Parse);
  EXPECT_THAT(rec.error().message, HasSubstr("rec.csv: line 4"));
  EXPECT_THAT(rec.error().message, HasSubstr("sensor 's1' appears twice"));
  EXPECT_THAT(rec.error().message, HasSubstr("also on line 2"));
}

TEST(SensorRecordingCsv, BadNumberNamesLineColumnAndValue) {
  auto rec = sensor_recording_from_table(recording_table("t,sensor,x,y,z\n0,s1,1,2,3\n1,s1,1,abc,3\n"));
  ASSERT_FALSE(rec);
  EXPECT_EQ(rec.error().code, ErrorCode::Parse);
  EXPECT_THAT(rec.error().message, HasSubstr("rec.csv: line 3, column 'y': 'abc'"));
  auto inf = sensor_recording_from_table(recording_table("t,sensor,x,y,z\n0,s1,1,2,inf\n"));
  ASSERT_FALSE(inf);
  EXPECT_THAT(inf.error().message, HasSubstr("line 2, column 'z': 'inf' is not a finite number"));
  auto bad_t = sensor_recording_from_table(recording_table("t,sensor,x,y,z\nnan,s1,1,2,3\n"));
  ASSERT_FALSE(bad_t);
  EXPECT_THAT(bad_t.error().message, HasSubstr("line 2, column 't': 'nan'"));
  auto bad_quality = sensor_recording_from_table(recording_table("t,sensor,x,y,z,quality\n0,s1,1,2,3,high\n"));
  ASSERT_FALSE(bad_quality);
  EXPECT_THAT(bad_quality.error().message, HasSubstr("line 2, column 'quality': 'high'"));
  auto bad_q = sensor_recording_from_table(recording_table("t,sensor,x,y,z,qw,qx,qy,qz\n0,s1,1,2,3,1,0,zero,0\n"));
  ASSERT_FALSE(bad_q);
  EXPECT_THAT(bad_q.error().message, HasSubstr("line 2, column 'qy': 'zero'"));
}

TEST(SensorRecordingCsv, PartlyMissingCellsAreErrors) {
  auto p = sensor_recording_from_table(recording_table("t,sensor,x,y,z\n0,s1,1,,3\n"));
  ASSERT_FALSE(p);
  EXPECT_THAT(p.error().message, HasSubstr("rec.csv: line 2, columns 'x','y','z': '1', '', '3'"));
  auto q = sensor_recording_from_table(recording_table("t,sensor,x,y,z,qw,qx,qy,qz\n0,s1,1,2,3,1,nan,0,0\n"));
  ASSERT_FALSE(q);
  EXPECT_THAT(q.error().message, HasSubstr("rec.csv: line 2, columns 'qw'..'qz': '1', 'nan', '0', '0'"));
  auto name = sensor_recording_from_table(recording_table("t,sensor,x,y,z\n0,,1,2,3\n"));
  ASSERT_FALSE(name);
  EXPECT_THAT(name.error().message, HasSubstr("rec.csv: line 2, column 'sensor': the sensor name is empty"));
}

TEST(SensorRecordingCsv, NonUnitQuaternionNamesTheLineAndValues) {
  auto rec = sensor_recording_from_table(
      recording_table("t,sensor,x,y,z,qw,qx,qy,qz\n0,s1,1,2,3,1,0,0,0\n0,s2,1,2,3,0.9,0.1,0,0\n"));
  ASSERT_FALSE(rec);
  EXPECT_EQ(rec.error().code, ErrorCode::Parse);
  EXPECT_THAT(rec.error().message, HasSubstr("rec.csv: line 3, columns 'qw'..'qz'"));
  EXPECT_THAT(rec.error().message, HasSubstr("(0.9, 0.1, 0, 0)"));
  EXPECT_THAT(rec.error().message, HasSubstr("norm"));
}

TEST(SensorRecordingCsv, MissingRequiredColumnIsNamed) {
  const std::vector<std::string> columns{"t", "sensor", "x", "y", "z"};
  for (std::size_t drop = 0; drop < columns.size(); ++drop) {
    std::string header;
    std::string row;
    for (std::size_t c = 0; c < columns.size(); ++c) {
      if (c == drop) continue;
      header += header.empty() ? "" : ",";
      header += columns[c];
      row += row.empty() ? "1" : ",1";
    }
    std::string text = header;
    text.append("\n").append(row).append("\n");
    auto rec = sensor_recording_from_table(recording_table(text));
    ASSERT_FALSE(rec) << "without " << columns[drop];
    EXPECT_EQ(rec.error().code, ErrorCode::NotFound);
    EXPECT_THAT(rec.error().message, HasSubstr("rec.csv: missing column '" + columns[drop] + "'"));
  }
}

TEST(SensorRecordingCsv, PartialQuaternionColumnsAreAnError) {
  auto rec = sensor_recording_from_table(recording_table("t,sensor,x,y,z,qw,qx,qy\n0,s1,1,2,3,1,0,0\n"));
  ASSERT_FALSE(rec);
  EXPECT_EQ(rec.error().code, ErrorCode::NotFound);
  EXPECT_THAT(rec.error().message, HasSubstr("rec.csv: has orientation column(s) 'qw', 'qx', 'qy' but not 'qz'"));
}

TEST(SensorRecordingCsv, FileWithoutDataRowsIsAnError) {
  auto header_only = sensor_recording_from_table(recording_table("t,sensor,x,y,z\n# nothing recorded\n"));
  ASSERT_FALSE(header_only);
  EXPECT_THAT(header_only.error().message, HasSubstr("rec.csv: no data rows"));
  testing::TempDir dir;
  const auto path = dir / "empty.csv";
  { std::ofstream out(path); }
  auto empty = read_sensor_recording(path);
  ASSERT_FALSE(empty);
  EXPECT_EQ(empty.error().code, ErrorCode::Parse);
  EXPECT_THAT(empty.error().message, HasSubstr(path.string()));
  EXPECT_THAT(empty.error().message, HasSubstr("empty"));
}

}  // namespace
}  // namespace hybridtrack::io
