// Whole-capture decoding (capture_decoder.hpp): every real IGSTK capture with its known
// counts, the golden vectors of ../shared/PROTOCOLS.md as raw byte captures, and garbage.
#include "hybridtrack/devices/protocol/capture_decoder.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cctype>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "hybridtrack/devices/protocol/capture_log.hpp"
#include "support/golden_frames.hpp"

namespace hybridtrack::devices {
namespace {

using hybridtrack::testing::kGoldenBx;
using hybridtrack::testing::kGoldenFob;

using ::testing::HasSubstr;
using Bytes = std::vector<std::uint8_t>;

using hybridtrack::testing::kIgstkCaptures;

std::map<TrackingStatus, std::size_t> by_status(const DecodedCapture& d) {
  std::map<TrackingStatus, std::size_t> n;
  for (const DecodedRecord& r : d.records) ++n[r.status];
  return n;
}

std::size_t count(const std::map<TrackingStatus, std::size_t>& n, TrackingStatus s) {
  const auto it = n.find(s);
  return it == n.end() ? 0 : it->second;
}

struct DecodedCounts {
  std::string file;
  bool fob = false;
  std::size_t records = 0, ok = 0, out_of_volume = 0, missing = 0, invalid = 0, problems = 0;
  std::string note;  // the note of every Ok record
};

class RealCaptureDecode : public ::testing::TestWithParam<DecodedCounts> {};

TEST_P(RealCaptureDecode, KnownCounts) {
  if (!std::filesystem::is_directory(kIgstkCaptures)) GTEST_SKIP() << "no real captures at " << kIgstkCaptures;
  const DecodedCounts& want = GetParam();
  const Result<CaptureLog> log = read_capture_log(kIgstkCaptures / want.file);
  ASSERT_TRUE(log.has_value()) << log.error().message;
  const DecodedCapture d = want.fob ? decode_fob_capture(*log) : decode_ndi_capture(*log);
  for (const CaptureProblem& p : d.problems) std::printf("[ problem  ] line %zu: %s\n", p.line, p.message.c_str());
  const auto n = by_status(d);
  EXPECT_EQ(d.records.size(), want.records);
  EXPECT_EQ(count(n, TrackingStatus::Ok), want.ok);
  EXPECT_EQ(count(n, TrackingStatus::OutOfVolume), want.out_of_volume);
  EXPECT_EQ(count(n, TrackingStatus::Missing), want.missing);
  EXPECT_EQ(count(n, TrackingStatus::Invalid), want.invalid);
  EXPECT_EQ(d.problems.size(), want.problems);
  for (const DecodedRecord& r : d.records) {
    EXPECT_GT(r.line, 0u);
    EXPECT_TRUE(r.t_s.has_value() || !want.fob);
    if (r.status == TrackingStatus::Ok || r.status == TrackingStatus::OutOfVolume) {
      ASSERT_TRUE(r.pose.has_value()) << "line " << r.line;
      ASSERT_TRUE(r.position_mm.has_value());
      EXPECT_NEAR((r.pose->translation() - *r.position_mm).norm(), 0.0, 1e-12);
      EXPECT_EQ(std::isnan(r.quality), want.fob);
    }
    if (r.status == TrackingStatus::Ok && !want.note.empty()) {
      EXPECT_EQ(r.note, want.note);
    }
  }
}

// clang-format off
INSTANTIATE_TEST_SUITE_P(Igstk, RealCaptureDecode, ::testing::Values(
    DecodedCounts{"flockofbirds_stream_03_21_2006.txt", true, 10, 10, 0, 0, 0, 0, "POSITION/QUATERNION"},
    DecodedCounts{"flockofbirds_stream_05_31_2006.txt", true, 11, 11, 0, 0, 0, 0, ""},
    // Bird 2's matrix record of line 54 is refused (not orthonormal): kept as Invalid, reported.
    DecodedCounts{"flockofbirds_stream_06_06_2006.txt", true, 22, 21, 0, 0, 1, 1, ""},
    DecodedCounts{"aurora_stream_03_30_2005_1.txt", false, 3210, 854, 0, 216, 2140, 0, "GX"},
    DecodedCounts{"aurora_stream_03_30_2005_2.txt", false, 1000, 780, 0, 220, 0, 0, "TX"},
    DecodedCounts{"aurora_stream_09_28_2005.txt", false, 30, 0, 0, 30, 0, 0, "TX"},
    // One ERRORxx reply.
    DecodedCounts{"aurora_stream_multichan_11_11_2005.txt", false, 21, 18, 0, 2, 1, 1, "TX"},
    // The host asked TX:0801: every reported pose is out of volume.
    DecodedCounts{"polaris_stream_03_31_2005_1.txt", false, 1000, 0, 762, 238, 0, 0, "TX"},
    DecodedCounts{"polaris_stream_03_31_2005_2.txt", false, 1000, 0, 858, 142, 0, 0, "TX"},
    DecodedCounts{"polaris_stream_08_31_2005_NDICommandInterpreter.txt", false, 604, 195, 0, 259, 150, 0, ""}),
    [](const ::testing::TestParamInfo<DecodedCounts>& param_info) {
      std::string name = param_info.param.file.substr(0, param_info.param.file.find('.'));
      for (char& c : name) {
        if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
      }
      return name;
    });
// clang-format on

TEST(FobBytesDecode, GoldenVectorInGroupMode) {
  Bytes stream;
  for (int i = 0; i < 3; ++i) stream.insert(stream.end(), kGoldenFob.begin(), kGoldenFob.end());
  const DecodedCapture d = decode_fob_bytes(stream, FobRecordLayout{FobRecordFormat::PositionQuaternion, false, true},
                                            FobPositionScale::Inches36);
  EXPECT_TRUE(d.problems.empty());
  ASSERT_EQ(d.records.size(), 3u);
  for (std::size_t i = 0; i < 3; ++i) {
    const DecodedRecord& r = d.records[i];
    EXPECT_EQ(r.line, 15 * i);  // byte offset
    EXPECT_EQ(r.sensor, 2u);
    EXPECT_EQ(r.status, TrackingStatus::Ok);
    EXPECT_EQ(r.note, "POSITION/QUATERNION");
    ASSERT_TRUE(r.pose.has_value());
    EXPECT_NEAR(r.pose->translation().x(), 9.9976 * 25.4, 0.01);
    EXPECT_NEAR(r.pose->translation().y(), -5.0010 * 25.4, 0.01);
    EXPECT_NEAR(r.pose->translation().z(), 0.0, 1e-9);
    EXPECT_NEAR(r.pose->rotation().w(), 1.0, 1e-9);
    EXPECT_TRUE(std::isnan(r.quality));
  }
}

TEST(FobBytesDecode, WrongLayoutAndGarbageAreReported) {
  // Without group mode the address byte is one byte too many: the next record start finds
  // a record of the wrong length; garbage without and with phasing bits.
  Bytes garbage;
  for (int i = 0; i < 40; ++i) {
    for (const char c : std::string("not a capture ")) garbage.push_back(static_cast<std::uint8_t>(c));
    garbage.push_back(0xFF);
    garbage.push_back(0x91);
  }
  const DecodedCapture d = decode_fob_bytes(garbage, FobRecordLayout{FobRecordFormat::PositionQuaternion, false, true},
                                            FobPositionScale::Inches36);
  EXPECT_FALSE(d.problems.empty());
  for (const DecodedRecord& r : d.records) EXPECT_NE(r.status, TrackingStatus::Ok);
  bool rejected = false;
  for (const CaptureProblem& p : d.problems) rejected = rejected || p.message.find("rejected") != std::string::npos;
  EXPECT_TRUE(rejected);
}

TEST(NdiBytesDecode, GoldenBxFrame) {
  Bytes stream = kGoldenBx;
  stream.insert(stream.end(), kGoldenBx.begin(), kGoldenBx.end());
  const DecodedCapture d = decode_ndi_bytes(stream);
  EXPECT_TRUE(d.problems.empty());
  ASSERT_EQ(d.records.size(), 4u);
  const DecodedRecord& valid = d.records[0];
  EXPECT_EQ(valid.sensor, 1u);
  EXPECT_EQ(valid.status, TrackingStatus::Ok);
  EXPECT_EQ(valid.note, "BX");
  ASSERT_TRUE(valid.pose.has_value());
  EXPECT_NEAR(valid.pose->translation().x(), 10.5, 1e-6);
  EXPECT_NEAR(valid.pose->translation().y(), -20.25, 1e-6);
  EXPECT_NEAR(valid.pose->translation().z(), 300.0, 1e-6);
  EXPECT_NEAR(valid.quality, 0.125, 1e-9);
  EXPECT_EQ(d.records[1].sensor, 2u);
  EXPECT_EQ(d.records[1].status, TrackingStatus::Missing);
  EXPECT_FALSE(d.records[1].pose.has_value());
  EXPECT_EQ(d.records[2].line, kGoldenBx.size());  // byte offset of the second frame
}

TEST(NdiBytesDecode, TextRepliesAndErrors) {
  std::string text = format_ndi_reply("RESET") + format_ndi_reply("ERROR04") + format_ndi_reply("garbage");
  const Bytes stream(text.begin(), text.end());
  const DecodedCapture d = decode_ndi_bytes(stream);
  EXPECT_TRUE(d.records.empty());
  ASSERT_EQ(d.problems.size(), 2u);
  EXPECT_THAT(d.problems[0].message, HasSubstr("ERROR04"));
  EXPECT_THAT(d.problems[1].message, HasSubstr("TX"));
}

TEST(NdiBytesDecode, GarbageIsReportedNotDecoded) {
  Bytes garbage = {0xC4, 0xA5, 0x10, 0x00, 0x12, 0x34};
  for (const char c : std::string("hello\rworld\r\x01\x02 trailing")) garbage.push_back(static_cast<std::uint8_t>(c));
  const DecodedCapture d = decode_ndi_bytes(garbage);
  EXPECT_TRUE(d.records.empty());
  EXPECT_GE(d.problems.size(), 3u);
}

TEST(NdiCaptureDecode, ReplyBeforeAnyCommandAndBadCrc) {
  const Result<CaptureLog> log =
      parse_capture_log("sent:0001 = TX:0001\nrecv:0001 = OKAY0000\n\nrecv:0002 = OKAYA896\n", "test.log");
  ASSERT_TRUE(log.has_value()) << log.error().message;
  const DecodedCapture d = decode_ndi_capture(*log);
  EXPECT_TRUE(d.records.empty());
  EXPECT_GE(d.problems.size(), 2u);  // the command's CRC, the reply's CRC, OKAY to a TX
}

}  // namespace
}  // namespace hybridtrack::devices
