// Device CSV (what `hybridtrack decode` prints) read back as samples: decode's own output,
// a round trip from an NDI Track export through format_device_csv, and bad rows named by
// line and column.
#include "hybridtrack/io/device_csv.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <numbers>
#include <string>
#include <vector>

#include "hybridtrack/io/ndi_track_export.hpp"
#include "temp_dir.hpp"

namespace hybridtrack::io {
namespace {

using ::testing::HasSubstr;

Result<std::vector<Sample>> dcsv_parse(const std::string& text, const DeviceCsvOptions& options = {}) {
  auto table = CsvTable::parse(text, "device.csv");
  if (!table) return std::unexpected(table.error());
  return device_csv_samples(*table, options);
}

// Rows as `hybridtrack decode ndi` prints them (t,line,sensor,status,x,y,z,qw,qx,qy,qz,quality,note).
const std::string kDecodedNdi =
    "t,line,sensor,status,x,y,z,qw,qx,qy,qz,quality,note\n"
    "0.016667,12,10,OK,12.5000,-3.2500,-250.0000,1.000000,0.000000,0.000000,0.000000,0.14,TX\n"
    "0.016667,12,11,MISSING,,,,,,,,,TX\n"
    "0.033333,15,10,OUT_OF_VOLUME,13.0000,-3.0000,-251.0000,0.707107,0.707107,0.000000,0.000000,0.31,TX\n"
    "0.033333,15,11,INVALID,,,,,,,,,TX\n";

TEST(DeviceCsv, ReadsWhatDecodePrints) {
  DeviceCsvOptions options;
  options.device_id = 2;
  options.source = Source::Em;
  auto samples = dcsv_parse(kDecodedNdi, options);
  ASSERT_TRUE(samples) << samples.error().message;
  ASSERT_EQ(samples->size(), 4u);
  const Sample& a = (*samples)[0];
  EXPECT_EQ(a.device_id, 2u);
  EXPECT_EQ(a.source, Source::Em);
  EXPECT_EQ(a.sensor_id, 10u);
  EXPECT_EQ(a.status, TrackingStatus::Ok);
  EXPECT_DOUBLE_EQ(a.time.device_s, 0.016667);
  EXPECT_EQ(a.time.host_s, a.time.device_s);
  EXPECT_TRUE(a.pose.translation().isApprox(Eigen::Vector3d(12.5, -3.25, -250.0)));
  EXPECT_DOUBLE_EQ(a.device_quality, 0.14);
  EXPECT_TRUE(std::isinf(a.error_mm));
  const Sample& missing = (*samples)[1];
  EXPECT_EQ(missing.sensor_id, 11u);
  EXPECT_EQ(missing.status, TrackingStatus::Missing);
  EXPECT_TRUE(std::isnan(missing.device_quality));
  const Sample& oov = (*samples)[2];
  EXPECT_EQ(oov.status, TrackingStatus::OutOfVolume);
  EXPECT_NEAR(oov.pose.rotation().angularDistance(
                  Eigen::Quaterniond(Eigen::AngleAxisd(std::numbers::pi / 2.0, Eigen::Vector3d::UnitX()))),
              0.0, 1e-5);
  EXPECT_EQ((*samples)[3].status, TrackingStatus::Invalid);
}

TEST(DeviceCsv, QualityIsOptionalAndColumnsMayComeInAnyOrder) {
  auto samples = dcsv_parse(
      "qw,qx,qy,qz,x,y,z,status,sensor,t\n"
      "1,0,0,0,1,2,3,ok,0,0.5\n"
      "1,0,0,0,1,2,4,OK,0,0.5\n");
  ASSERT_TRUE(samples) << samples.error().message;
  ASSERT_EQ(samples->size(), 2u);
  EXPECT_TRUE(std::isnan((*samples)[0].device_quality));
  EXPECT_DOUBLE_EQ((*samples)[1].pose.translation().z(), 4.0);
}

TEST(DeviceCsv, AnNdiTrackExportRoundTripsThroughTheFormat) {
  const std::string d1 = "Port 1: sensor A";
  const std::string d2 = "Port 2: sensor B";
  const std::string head = "\tFrame\tFace\tState\tQ0\tQx\tQy\tQz\tTx\tTy\tTz\tError\tMarkers";
  const std::string text = "Tools\t" + d1 + head + "\t" + d2 + head + "\n" + "2\t" + d1 +
                           "\t800\t1\tOK\t0.7071\t0.7071\t0.0000\t0.0000\t10.125\t-20.500\t-300.250\t0.120\t0\t" + d2 +
                           "\t800\t1\tMISSING\t\t\t\t\t\t\t\t\t\n" + "2\t" + d1 +
                           "\t808\t1\tOK\t0.5000\t0.5000\t0.5000\t0.5000\t11.000\t-21.000\t-301.000\t0.130\t0\t" + d2 +
                           "\t808\t1\tOK\t1.0000\t0.0000\t0.0000\t0.0000\t50.000\t60.000\t-200.000\t0.090\t0\n";
  auto rec = parse_ndi_track_export(text, "aurora.tsv", NdiTrackOptions{kAuroraFrameCounterHz});
  ASSERT_TRUE(rec) << rec.error().message;
  const std::vector<Sample> original = ndi_track_samples(*rec, 1, Source::Em);
  ASSERT_EQ(original.size(), 4u);

  testing::TempDir dir;
  {
    std::ofstream out(dir / "aurora.csv", std::ios::binary);
    out << format_device_csv(original);
  }
  auto back = read_device_csv(dir / "aurora.csv", DeviceCsvOptions{1, Source::Em});
  ASSERT_TRUE(back) << back.error().message;
  ASSERT_EQ(back->size(), original.size());
  for (std::size_t i = 0; i < original.size(); ++i) {
    const Sample& a = original[i];
    const Sample& b = (*back)[i];
    EXPECT_EQ(b.device_id, a.device_id);
    EXPECT_EQ(b.source, a.source);
    EXPECT_EQ(b.sensor_id, a.sensor_id) << i;
    EXPECT_EQ(b.status, a.status) << i;
    EXPECT_NEAR(b.time.device_s, a.time.device_s, 1e-9) << i;
    EXPECT_EQ(b.time.host_s, b.time.device_s);
    EXPECT_LT(translation_distance_mm(a.pose, b.pose), 1e-6) << i;
    EXPECT_LT(rotation_distance_rad(a.pose, b.pose), 1e-8) << i;
    if (std::isnan(a.device_quality)) {
      EXPECT_TRUE(std::isnan(b.device_quality)) << i;
    } else {
      EXPECT_NEAR(b.device_quality, a.device_quality, 1e-6) << i;
    }
  }
  EXPECT_DOUBLE_EQ((*back)[2].time.device_s, 0.025);
}

TEST(DeviceCsv, BadRowsNameTheFileLineColumnAndValue) {
  struct BadRow {
    std::string row;
    std::string expected;
  };
  const std::vector<BadRow> cases{
      {",3,1,OK,1,2,3,1,0,0,0,,", "device.csv: line 3, column 't': empty"},
      {"abc,3,1,OK,1,2,3,1,0,0,0,,", "device.csv: line 3, column 't': 'abc' is not a finite number"},
      {"0.5,3,1,OK,1,2,3,1,0,0,0,,", "line 3, column 't': 0.5 s is earlier than 1 s on line 2"},
      {"2,3,-1,OK,1,2,3,1,0,0,0,,", "line 3, column 'sensor': '-1' is not an unsigned 32-bit integer"},
      {"2,3,4294967296,OK,1,2,3,1,0,0,0,,", "'4294967296' is not an unsigned 32-bit integer"},
      {"2,3,1,FINE,1,2,3,1,0,0,0,,", "line 3, column 'status': 'FINE' is not a status"},
      {"2,3,1,OK,1,2,3,,,,,,POSITION", "line 3, columns 'x'..'qz': 4 of the 7 pose cells are empty"},
      {"2,3,1,OK,,,,,,,,,", "line 3, columns 'x'..'qz': empty, but the status is OK"},
      {"2,3,1,OK,1,y,3,1,0,0,0,,", "line 3, column 'y': 'y' is not a finite number"},
      {"2,3,1,OK,1,2,3,0.5,0,0,0,,", "line 3, columns 'qw'..'qz': quaternion (0.5, 0, 0, 0) has norm 0.5"},
      {"2,3,1,OK,1,2,3,1,0,0,0,q,", "line 3, column 'quality': 'q' is not a finite number"},
  };
  for (const BadRow& c : cases) {
    const std::string text =
        "t,line,sensor,status,x,y,z,qw,qx,qy,qz,quality,note\n"
        "1,2,1,OK,1,2,3,1,0,0,0,0.1,TX\n" +
        c.row + "\n";
    auto samples = dcsv_parse(text);
    ASSERT_FALSE(samples) << c.row;
    EXPECT_EQ(samples.error().code, ErrorCode::Parse) << c.row;
    EXPECT_THAT(samples.error().message, HasSubstr(c.expected)) << c.row;
  }
}

TEST(DeviceCsv, MissingColumnsAndEmptyFilesAreRefused) {
  auto no_status = dcsv_parse("t,sensor,x,y,z,qw,qx,qy,qz\n0,1,1,2,3,1,0,0,0\n");
  ASSERT_FALSE(no_status);
  EXPECT_EQ(no_status.error().code, ErrorCode::NotFound);
  EXPECT_THAT(no_status.error().message, HasSubstr("device.csv: missing column 'status'"));

  auto no_rows = dcsv_parse("t,sensor,status,x,y,z,qw,qx,qy,qz\n");
  ASSERT_FALSE(no_rows);
  EXPECT_EQ(no_rows.error().code, ErrorCode::InvalidArgument);
  EXPECT_THAT(no_rows.error().message, HasSubstr("no data rows"));

  auto absent = read_device_csv("/nonexistent/device.csv");
  ASSERT_FALSE(absent);
  EXPECT_EQ(absent.error().code, ErrorCode::Io);
}

}  // namespace
}  // namespace hybridtrack::io
