// NDI Track / ToolBox tab-separated exports: the PROTOCOLS.md example as a golden vector,
// several tools, Latin-1 descriptions, trailing tabs, a cut last line, repeated frames,
// MISSING rows, bad values named by line and field, and the conversion to samples.
#include "hybridtrack/io/ndi_track_export.hpp"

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

/// The 13 header names of one tool block.
std::string ndi_header_block(const std::string& description) {
  return description + "\tFrame\tFace\tState\tQ0\tQx\tQy\tQz\tTx\tTy\tTz\tError\tMarkers";
}

/// One tool block of a frame line: an OK pose (identity rotation) at `x`.
std::string ndi_ok_block(const std::string& description, unsigned counter, double x) {
  return description + "\t" + std::to_string(counter) + "\t1\tOK\t1.0000\t0.0000\t0.0000\t0.0000\t" +
         std::to_string(x) + "\t-20.000\t-300.000\t0.120\t4";
}

/// A MISSING block with the pose fields empty, as NDI Track leaves them.
std::string ndi_missing_block(const std::string& description, unsigned counter) {
  return description + "\t" + std::to_string(counter) + "\t1\tMISSING\t\t\t\t\t\t\t\t\t";
}

NdiTrackOptions ndi_rate(double hz) {
  NdiTrackOptions o;
  o.frame_counter_hz = hz;
  return o;
}

Result<NdiTrackRecording> ndi_parse(const std::string& text, double hz = kPolarisFrameCounterHz) {
  return parse_ndi_track_export(text, "track.tsv", ndi_rate(hz));
}

// The made-up example of PROTOCOLS.md section 5, tabs as they are in a file.
const std::string kNdiExample =
    "Tools\tPort 1: sensor A\tFrame\tFace\tState\tQ0\tQx\tQy\tQz\tTx\tTy\tTz\tError\tMarkers\n"
    "1\tPort 1: sensor A\t1000\t1\tOK\t1.0000\t0.0000\t0.0000\t0.0000\t10.000\t-20.000\t-300.000\t0.120\t0\n";

// --- known answers ------------------------------------------------------------------------

TEST(NdiTrackExport, TheProtocolsExampleIsOneOkFrameOfOneTool) {
  testing::TempDir dir;
  {
    std::ofstream out(dir / "example.tsv", std::ios::binary);
    out << kNdiExample;
  }
  auto rec = read_ndi_track_export(dir / "example.tsv", ndi_rate(kAuroraFrameCounterHz));
  ASSERT_TRUE(rec) << rec.error().message;
  ASSERT_EQ(rec->tools.size(), 1u);
  const NdiTrackTool& tool = rec->tools[0];
  EXPECT_EQ(tool.description, "Port 1: sensor A");
  ASSERT_EQ(tool.frames.size(), 1u);
  const NdiTrackFrame& f = tool.frames[0];
  EXPECT_EQ(f.counter, 1000u);
  EXPECT_EQ(f.t_s, 0.0);
  EXPECT_EQ(f.state, "OK");
  EXPECT_EQ(f.status, TrackingStatus::Ok);
  ASSERT_TRUE(f.T_tracker_tool.has_value());
  EXPECT_TRUE(f.T_tracker_tool->translation().isApprox(Eigen::Vector3d(10.0, -20.0, -300.0)));
  EXPECT_NEAR(f.T_tracker_tool->rotation().angularDistance(Eigen::Quaterniond::Identity()), 0.0, 1e-12);
  EXPECT_DOUBLE_EQ(f.error_mm, 0.120);
  ASSERT_TRUE(f.markers.has_value());
  EXPECT_EQ(*f.markers, 0u);
  EXPECT_EQ(f.line, 2u);
  EXPECT_EQ(rec->first_counter, 1000u);
  EXPECT_EQ(rec->data_lines, 1u);
  EXPECT_EQ(rec->duplicate_frames, 0u);
  EXPECT_FALSE(rec->truncated_line.has_value());
  EXPECT_EQ(rec->frame_counter_hz, kAuroraFrameCounterHz);
}

TEST(NdiTrackExport, TimesComeFromTheCounterAndTheGivenRate) {
  // An Aurora line every 8th count of a 320/s counter: 25 ms apart.
  const std::string text = "Tools\t" + ndi_header_block("Port 1: a") + "\n" +     //
                           "1\t" + ndi_ok_block("Port 1: a", 5000, 1.0) + "\n" +  //
                           "1\t" + ndi_ok_block("Port 1: a", 5008, 2.0) + "\n" +  //
                           "1\t" + ndi_ok_block("Port 1: a", 5016, 3.0) + "\n";
  auto rec = ndi_parse(text, kAuroraFrameCounterHz);
  ASSERT_TRUE(rec) << rec.error().message;
  ASSERT_EQ(rec->tools[0].frames.size(), 3u);
  EXPECT_DOUBLE_EQ(rec->tools[0].frames[1].t_s, 0.025);
  EXPECT_DOUBLE_EQ(rec->tools[0].frames[2].t_s, 0.050);
  EXPECT_DOUBLE_EQ(rec->tools[0].frames[2].T_tracker_tool->translation().x(), 3.0);
}

TEST(NdiTrackExport, SeveralToolsWithMissingRowsBecomeSamplesInTimeOrder) {
  // A Polaris: counter 60/s, every 3rd written. Tool 2 is missing in the second frame.
  const std::string a = "Port 10: NDI-MF2 610066 T6d0-S00108 s/n:37B31800 Channel:0";
  const std::string b = "Port 11: stylus";
  const std::string text = "Tools\t" + ndi_header_block(a) + "\t" + ndi_header_block(b) + "\n" + "2\t" +
                           ndi_ok_block(a, 300, 1.0) + "\t" + ndi_ok_block(b, 300, 11.0) + "\n" + "2\t" +
                           ndi_ok_block(a, 303, 2.0) + "\t" + ndi_missing_block(b, 303) + "\n" + "2\t" +
                           ndi_ok_block(a, 306, 3.0) + "\t" + ndi_ok_block(b, 306, 13.0) + "\n";
  auto rec = ndi_parse(text);
  ASSERT_TRUE(rec) << rec.error().message;
  ASSERT_EQ(rec->tools.size(), 2u);
  EXPECT_EQ(rec->tools[0].description, a);
  EXPECT_EQ(rec->tools[1].description, b);
  ASSERT_EQ(rec->tools[1].frames.size(), 3u);
  const NdiTrackFrame& missing = rec->tools[1].frames[1];
  EXPECT_EQ(missing.state, "MISSING");
  EXPECT_EQ(missing.status, TrackingStatus::Missing);
  EXPECT_FALSE(missing.T_tracker_tool.has_value());
  EXPECT_TRUE(std::isnan(missing.error_mm));
  EXPECT_FALSE(missing.markers.has_value());
  EXPECT_DOUBLE_EQ(missing.t_s, 0.05);

  const std::vector<Sample> samples = ndi_track_samples(*rec, 3, Source::Optical);
  ASSERT_EQ(samples.size(), 6u);
  const std::vector<std::uint32_t> sensors{0, 1, 0, 1, 0, 1};
  const std::vector<double> times{0.0, 0.0, 0.05, 0.05, 0.1, 0.1};
  for (std::size_t i = 0; i < samples.size(); ++i) {
    EXPECT_EQ(samples[i].device_id, 3u);
    EXPECT_EQ(samples[i].source, Source::Optical);
    EXPECT_EQ(samples[i].sensor_id, sensors[i]) << i;
    EXPECT_DOUBLE_EQ(samples[i].time.device_s, times[i]) << i;
    EXPECT_EQ(samples[i].time.host_s, samples[i].time.device_s);
    EXPECT_TRUE(std::isinf(samples[i].error_mm));
  }
  EXPECT_EQ(samples[3].status, TrackingStatus::Missing);
  EXPECT_TRUE(std::isnan(samples[3].device_quality));
  EXPECT_EQ(samples[4].status, TrackingStatus::Ok);
  EXPECT_DOUBLE_EQ(samples[4].pose.translation().x(), 3.0);
  EXPECT_DOUBLE_EQ(samples[4].device_quality, 0.120);
}

TEST(NdiTrackExport, StatesMapToTrackingStatus) {
  const std::string d = "Port 1: a";
  const std::string pose = "\t1\t0\t0\t0\t1\t2\t3\t0.2\t0";
  const std::string text = "Tools\t" + ndi_header_block(d) + "\n" +                              //
                           "1\t" + d + "\t10\t1\tDISABLED\t\t\t\t\t\t\t\t\t\n" +                 //
                           "1\t" + d + "\t11\t1\tOut of Volume" + pose + "\n" +                  //
                           "1\t" + d + "\t12\t1\tPARTIALLY_OUT_OF_VOLUME\t\t\t\t\t\t\t\t\t\n" +  //
                           "1\t" + d + "\t13\t1\tSomething New" + pose + "\n" +                  //
                           "1\t" + d + "\t14\t1\tok" + pose + "\n";
  auto rec = ndi_parse(text);
  ASSERT_TRUE(rec) << rec.error().message;
  const std::vector<NdiTrackFrame>& f = rec->tools[0].frames;
  ASSERT_EQ(f.size(), 5u);
  EXPECT_EQ(f[0].status, TrackingStatus::Invalid);
  EXPECT_FALSE(f[0].T_tracker_tool.has_value());
  EXPECT_EQ(f[1].status, TrackingStatus::OutOfVolume);
  ASSERT_TRUE(f[1].T_tracker_tool.has_value());
  EXPECT_DOUBLE_EQ(f[1].T_tracker_tool->translation().z(), 3.0);
  EXPECT_EQ(f[2].status, TrackingStatus::OutOfVolume);
  EXPECT_FALSE(f[2].T_tracker_tool.has_value());
  EXPECT_EQ(f[3].state, "Something New");
  EXPECT_EQ(f[3].status, TrackingStatus::Invalid);
  EXPECT_FALSE(f[3].T_tracker_tool.has_value());
  EXPECT_EQ(f[4].status, TrackingStatus::Ok);

  // Out of volume without a pose becomes an Invalid sample, never a usable status on an identity pose.
  const std::vector<Sample> samples = ndi_track_samples(*rec, 0, Source::Em);
  EXPECT_EQ(samples[1].status, TrackingStatus::OutOfVolume);
  EXPECT_EQ(samples[2].status, TrackingStatus::Invalid);
}

// --- what real files hold -----------------------------------------------------------------

TEST(NdiTrackExport, Latin1DescriptionBytesBecomeUtf8) {
  const std::string d = "Port 2: Sonde \xE9t\xE9 \xB5";  // "Sonde été µ" in Latin-1
  auto rec = ndi_parse("Tools\t" + ndi_header_block(d) + "\n1\t" + ndi_ok_block(d, 7, 0.0) + "\n");
  ASSERT_TRUE(rec) << rec.error().message;
  EXPECT_EQ(rec->tools[0].description, "Port 2: Sonde \xC3\xA9t\xC3\xA9 \xC2\xB5");
  EXPECT_EQ(rec->tools[0].frames.size(), 1u);
}

TEST(NdiTrackExport, TrailingTabsAndCrlfAreAccepted) {
  const std::string d = "Port 1: a";
  const std::string text = "Tools\t" + ndi_header_block(d) + "\t\r\n" +  //
                           "1\t" + ndi_ok_block(d, 1, 1.0) + "\t\r\n" +  //
                           "\r\n" +                                      //
                           "1\t" + ndi_missing_block(d, 4) + "\t\r\n" +  //
                           "1\t" + ndi_missing_block(d, 7) + "\r\n";     // no trailing tab, Markers empty
  auto rec = ndi_parse(text);
  ASSERT_TRUE(rec) << rec.error().message;
  ASSERT_EQ(rec->tools.size(), 1u);
  ASSERT_EQ(rec->tools[0].frames.size(), 3u);
  EXPECT_EQ(rec->tools[0].frames[1].line, 4u);
  EXPECT_EQ(rec->tools[0].frames[2].status, TrackingStatus::Missing);
  EXPECT_FALSE(rec->truncated_line.has_value());
}

TEST(NdiTrackExport, ALastLineCutShortIsReportedAndDropped) {
  const std::string d = "Port 1: a";
  const std::string full = "1\t" + ndi_ok_block(d, 9, 3.0);
  for (const std::size_t keep : {std::size_t{1}, std::size_t{12}, full.size() - 2}) {
    const std::string text = "Tools\t" + ndi_header_block(d) + "\n" + "1\t" + ndi_ok_block(d, 3, 1.0) + "\n" + "1\t" +
                             ndi_ok_block(d, 6, 2.0) + "\n" + full.substr(0, keep);
    auto rec = ndi_parse(text);
    ASSERT_TRUE(rec) << keep << ": " << rec.error().message;
    EXPECT_EQ(rec->tools[0].frames.size(), 2u) << keep;
    ASSERT_TRUE(rec->truncated_line.has_value()) << keep;
    EXPECT_EQ(*rec->truncated_line, 4u);
    EXPECT_EQ(rec->data_lines, 2u);
  }
}

TEST(NdiTrackExport, AShortLineBeforeTheEndIsAnErrorNamingIt) {
  const std::string d = "Port 1: a";
  const std::string full = "1\t" + ndi_ok_block(d, 6, 2.0);
  const std::string text = "Tools\t" + ndi_header_block(d) + "\n" + "1\t" + ndi_ok_block(d, 3, 1.0) + "\n" +
                           full.substr(0, 20) + "\n" + "1\t" + ndi_ok_block(d, 9, 3.0) + "\n";
  auto rec = ndi_parse(text);
  ASSERT_FALSE(rec);
  EXPECT_EQ(rec.error().code, ErrorCode::Parse);
  EXPECT_THAT(rec.error().message, HasSubstr("track.tsv: line 3:"));
  EXPECT_THAT(rec.error().message, HasSubstr("needs 14"));
}

TEST(NdiTrackExport, AFrameWrittenTwiceIsKeptOnceAndCounted) {
  const std::string d = "Port 1: a";
  const std::string twice = "1\t" + ndi_ok_block(d, 6, 2.0) + "\n";
  const std::string text = "Tools\t" + ndi_header_block(d) + "\n" + "1\t" + ndi_ok_block(d, 3, 1.0) + "\n" + twice +
                           twice + twice + "1\t" + ndi_ok_block(d, 9, 3.0) + "\n";
  auto rec = ndi_parse(text);
  ASSERT_TRUE(rec) << rec.error().message;
  const NdiTrackTool& tool = rec->tools[0];
  ASSERT_EQ(tool.frames.size(), 3u);
  EXPECT_EQ(tool.frames[1].counter, 6u);
  EXPECT_EQ(tool.frames[1].line, 3u);  // the first copy is kept
  EXPECT_EQ(tool.frames[2].counter, 9u);
  EXPECT_EQ(tool.duplicates, 2u);
  EXPECT_EQ(rec->duplicate_frames, 2u);
  EXPECT_EQ(rec->data_lines, 5u);
  // Strictly increasing times: ready for temporal calibration.
  EXPECT_LT(tool.frames[1].t_s, tool.frames[2].t_s);
}

// --- bad input ----------------------------------------------------------------------------

TEST(NdiTrackExport, BadNumbersNameTheFileLineFieldAndValue) {
  struct BadCase {
    std::string frame_line;
    std::string expected;
  };
  const std::string d = "Port 1: sensor A";
  const std::vector<BadCase> cases{
      {"1\t" + d + "\t1000\t1\tOK\t1.0000\tabc\t0\t0\t10\t-20\t-300\t0.12\t0",
       "track.tsv: line 2, field 7 ('Qx' of tool 'Port 1: sensor A'): 'abc' is not a number"},
      {"1\t" + d + "\t1000\t1\tOK\t1\t0\t0\t0\t10\t-20\t1e999\t0.12\t0", "field 12 ('Tz'"},
      {"1\t" + d + "\t1000\t1\tOK\t1\t0\t0\t0\t10\t-20\t-300\tx.1\t0",
       "line 2, field 13 ('Error' of tool 'Port 1: sensor A'): 'x.1' is not a number"},
      {"1\t" + d + "\t10.5\t1\tOK\t1\t0\t0\t0\t10\t-20\t-300\t0.12\t0",
       "line 2, field 3 ('Frame' of tool 'Port 1: sensor A'): '10.5' is not a frame counter"},
      {"1\t" + d + "\t-3\t1\tOK\t1\t0\t0\t0\t10\t-20\t-300\t0.12\t0", "'-3' is not a frame counter"},
      {"1\t" + d + "\t1000\t1\tOK\t1\t0\t0\t0\t10\t-20\t-300\t0.12\tfour",
       "line 2, field 14 ('Markers' of tool 'Port 1: sensor A'): 'four' is not a marker count"},
      {"1\t" + d + "\t1000\t1\tOK\t0.9\t0\t0\t0\t10\t-20\t-300\t0.12\t0",
       "line 2, fields 6..9 ('Q0'..'Qz' of tool 'Port 1: sensor A'): quaternion (0.9, 0, 0, 0) has norm 0.9"},
      {"1\t" + d + "\t1000\t1\tOK\t\t\t\t\t\t\t\t\t",
       "line 2, field 6 ('Q0' of tool 'Port 1: sensor A'): '' is not a number"},
      {"x\t" + d + "\t1000\t1\tOK\t1\t0\t0\t0\t10\t-20\t-300\t0.12\t0",
       "line 2, field 1 ('Tools'): 'x' is not a tool count"},
      {"2\t" + d + "\t1000\t1\tOK\t1\t0\t0\t0\t10\t-20\t-300\t0.12\t0", "2 tool blocks, but the header has 1"},
      {"1\tPort 9: other\t1000\t1\tOK\t1\t0\t0\t0\t10\t-20\t-300\t0.12\t0",
       "line 2, field 2 ('description' of tool 'Port 9: other'): tool 'Port 9: other' is not one of the header's 1 "
       "tools"},
      {"1\t" + d + "\t1000\t1\tOK\t1\t0\t0\t0\t10\t-20\t-300\t0.12\t0\textra\tmore",
       "16 fields, but its count 1 needs 14"},
  };
  for (const BadCase& c : cases) {
    // The bad line is followed by a good one, so it is never taken for a cut last line.
    const std::string text =
        "Tools\t" + ndi_header_block(d) + "\n" + c.frame_line + "\n" + "1\t" + ndi_ok_block(d, 2000, 0.0) + "\n";
    auto rec = ndi_parse(text);
    ASSERT_FALSE(rec) << c.frame_line;
    EXPECT_EQ(rec.error().code, ErrorCode::Parse);
    EXPECT_THAT(rec.error().message, HasSubstr(c.expected)) << c.frame_line;
  }
}

TEST(NdiTrackExport, ACounterThatGoesBackIsAnError) {
  const std::string d = "Port 1: a";
  const std::string text = "Tools\t" + ndi_header_block(d) + "\n" + "1\t" + ndi_ok_block(d, 30, 1.0) + "\n" + "1\t" +
                           ndi_ok_block(d, 27, 2.0) + "\n";
  auto rec = ndi_parse(text);
  ASSERT_FALSE(rec);
  EXPECT_THAT(rec.error().message, HasSubstr("line 3, field 3 ('Frame' of tool 'Port 1: a'): counter 27 goes back "
                                             "from 30 (line 2)"));
}

TEST(NdiTrackExport, BadHeadersAreRefused) {
  const std::string d = "Port 1: a";
  const std::string frame = "1\t" + ndi_ok_block(d, 3, 1.0) + "\n";
  auto no_tools = ndi_parse("Sample\t" + ndi_header_block(d) + "\n" + frame);
  ASSERT_FALSE(no_tools);
  EXPECT_THAT(no_tools.error().message, HasSubstr("line 1, field 1: 'Sample' is not 'Tools'"));

  std::string renamed = ndi_header_block(d);
  renamed.replace(renamed.find("Qy"), 2, "Qq");
  auto bad_name = ndi_parse("Tools\t" + renamed + "\n" + frame);
  ASSERT_FALSE(bad_name);
  EXPECT_THAT(bad_name.error().message, HasSubstr("line 1, field 8: 'Qq' where the header has 'Qy'"));

  auto short_header = ndi_parse("Tools\t" + d + "\tFrame\tFace\n" + frame);
  ASSERT_FALSE(short_header);
  EXPECT_THAT(short_header.error().message, HasSubstr("4 header fields"));

  auto header_only = ndi_parse("Tools\t" + ndi_header_block(d) + "\n");
  ASSERT_FALSE(header_only);
  EXPECT_THAT(header_only.error().message, HasSubstr("track.tsv: no frames"));

  auto empty = ndi_parse("\n\n");
  ASSERT_FALSE(empty);
  EXPECT_THAT(empty.error().message, HasSubstr("track.tsv: empty"));
}

TEST(NdiTrackExport, TheCounterRateIsRequired) {
  for (const double hz : {std::nan(""), 0.0, -60.0, HUGE_VAL}) {
    auto rec = parse_ndi_track_export(kNdiExample, "track.tsv", ndi_rate(hz));
    ASSERT_FALSE(rec) << hz;
    EXPECT_EQ(rec.error().code, ErrorCode::InvalidArgument);
    EXPECT_THAT(rec.error().message, HasSubstr("frame_counter_hz"));
  }
  auto defaulted = parse_ndi_track_export(kNdiExample, "track.tsv", NdiTrackOptions{});
  EXPECT_FALSE(defaulted);
}

TEST(NdiTrackExport, AnUnreadableFileIsAnIoError) {
  auto rec = read_ndi_track_export("/nonexistent/track.tsv", ndi_rate(60.0));
  ASSERT_FALSE(rec);
  EXPECT_EQ(rec.error().code, ErrorCode::Io);
  EXPECT_THAT(rec.error().message, HasSubstr("/nonexistent/track.tsv"));
}

TEST(NdiTrackExport, TheModifiedNdiCsvOfRealDataIsNotThisFormat) {
  // andrewraz_ndi holds a comma-separated file written by modified NDI sample code, not an
  // NDI Track export: the reader must refuse it, not misread it.
  const std::filesystem::path file =
      std::filesystem::path(HYBRIDTRACK_REALDATA_DIR) / "andrewraz_ndi" / "NDIdata_snakeravenTest_2_2_21.csv";
  if (!std::filesystem::exists(file)) GTEST_SKIP() << file << " is absent";
  auto rec = read_ndi_track_export(file, ndi_rate(kAuroraFrameCounterHz));
  ASSERT_FALSE(rec);
  EXPECT_EQ(rec.error().code, ErrorCode::Parse);
  EXPECT_THAT(rec.error().message, HasSubstr("line 1, field 1: 'Test Date:' is not 'Tools'"));
}

}  // namespace
}  // namespace hybridtrack::io
