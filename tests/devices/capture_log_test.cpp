#include "hybridtrack/devices/protocol/capture_log.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "support/golden_frames.hpp"
#include "support/hex_bytes.hpp"

namespace hybridtrack::devices {
namespace {

using hybridtrack::testing::kIgstkCaptures;

using hybridtrack::testing::bytes_of;

using ::testing::ElementsAre;
using ::testing::HasSubstr;

CaptureLog parse_ok(std::string_view text) {
  auto log = parse_capture_log(text, "test.txt");
  EXPECT_TRUE(log.has_value()) << (log ? "" : log.error().message);
  return log ? *log : CaptureLog{};
}

Error parse_error(std::string_view text) {
  auto log = parse_capture_log(text, "test.txt");
  EXPECT_FALSE(log.has_value()) << "parsed although an error was expected:\n" << text;
  return log ? Error{} : log.error();
}

// ---------------------------------------------------------------------------------------
// igstk-serial

constexpr std::string_view kIgstk =
    "24438055413.188282  :    (DEBUG) # recorded Wed May 31 16:43:33 2006\n"
    "\n"
    "24438055413.189693  :    (INFO) 1. command[2] O\\x01\n"
    "24438055413.194214  :    (INFO) 1. receive[2] \\x03<\n"
    "24438055413.270386  :    (INFO) 6. receive[10] 6DFOB     \n"
    "24438055413.380455  :    (INFO) 12. receive[13] \\xB2\\x09\\x04yP~\\x18\\x1F\\\\\\x01\\x17u\\x00\n"
    "1128005797.3086617  :    (WARNING) 1. command[10] INIT:E3A5\\x0D\n";

TEST(CaptureLogIgstk, EntriesInOrderWithDirectionBytesTimeAndLine) {
  const CaptureLog log = parse_ok(kIgstk);
  EXPECT_EQ(log.format, "igstk-serial");
  EXPECT_EQ(log.skipped_lines, 1u);  // the "# recorded" header; the blank line is not counted
  ASSERT_EQ(log.entries.size(), 5u);

  EXPECT_EQ(log.entries[0].direction, Direction::ToDevice);
  EXPECT_THAT(log.entries[0].bytes, ElementsAre('O', 0x01));
  ASSERT_TRUE(log.entries[0].t_s.has_value());
  EXPECT_DOUBLE_EQ(*log.entries[0].t_s, 24438055413.189693);
  EXPECT_EQ(log.entries[0].line, 3u);

  EXPECT_EQ(log.entries[1].direction, Direction::FromDevice);
  EXPECT_THAT(log.entries[1].bytes, ElementsAre(0x03, '<'));
  EXPECT_EQ(log.entries[1].line, 4u);

  // Trailing blanks are payload: the model id is padded to 10 characters.
  EXPECT_EQ(log.entries[2].bytes, bytes_of("6DFOB     "));

  // `\\` is one backslash (0x5C, the QUATERNION command byte in other contexts).
  EXPECT_THAT(log.entries[3].bytes,
              ElementsAre(0xB2, 0x09, 0x04, 'y', 'P', '~', 0x18, 0x1F, 0x5C, 0x01, 0x17, 'u', 0x00));

  EXPECT_EQ(log.entries[4].bytes, bytes_of("INIT:E3A5\r"));
  EXPECT_EQ(log.entries[4].line, 7u);
}

TEST(CaptureLogIgstk, EmptyPayloadAndCrLfLineEnds) {
  const CaptureLog log = parse_ok("1.5  :    (INFO) 1. command[0]\r\n2.5  :    (INFO) 1. receive[1] A\r\n");
  ASSERT_EQ(log.entries.size(), 2u);
  EXPECT_TRUE(log.entries[0].bytes.empty());
  EXPECT_EQ(log.entries[1].bytes, bytes_of("A"));  // the CR of CRLF is not payload
  EXPECT_DOUBLE_EQ(*log.entries[1].t_s, 2.5);
}

TEST(CaptureLogIgstk, LengthMismatchIsAParseErrorNamingTheLine) {
  const Error e = parse_error("1.0  :    (INFO) 1. command[1] O\n2.0  :    (INFO) 1. receive[3] \\x03<\n");
  EXPECT_EQ(e.code, ErrorCode::Parse);
  EXPECT_THAT(e.message, HasSubstr("test.txt: line 2"));
  EXPECT_THAT(e.message, HasSubstr("declares 3 bytes, the entry holds 2"));
}

TEST(CaptureLogIgstk, BadEscapesAreParseErrors) {
  for (const std::string_view payload : {"\\q", "\\x4", "\\xZZ", "ab\\"}) {
    SCOPED_TRACE(std::string(payload));
    const std::string text = "1.0  :    (INFO) 1. command[1] " + std::string(payload) + "\n";
    const Error e = parse_error(text);
    EXPECT_EQ(e.code, ErrorCode::Parse);
    EXPECT_THAT(e.message, HasSubstr("line 1: bad escape"));
  }
}

TEST(CaptureLogIgstk, MissingByteCountIsAParseError) {
  const Error e = parse_error("1.0  :    (INFO) 1. command[] O\n");
  EXPECT_EQ(e.code, ErrorCode::Parse);
  EXPECT_THAT(e.message, HasSubstr("line 1"));
}

// ---------------------------------------------------------------------------------------
// ndi-sample

constexpr std::string_view kNdiSample =
    "<div class=\"moz-text-flowed\" style=\"font-family: -moz-fixed\">14:38:33< RESETBE6F\n"
    "\n"
    "14:38:33> INIT \n"
    "\n"
    "14:38:33< Aurora Control Firmware\n"
    "NDI S/N: A3-X0114\n"
    "01A8\n"
    "\n"
    "> GX:C60B\n"
    "\n"
    "< MISSING\n"
    "8087\n"
    "\n"
    "</div>\n";

TEST(CaptureLogNdiSample, MultiLineRepliesTimesAndTheHtmlWrapper) {
  const CaptureLog log = parse_ok(kNdiSample);
  EXPECT_EQ(log.format, "ndi-sample");
  EXPECT_EQ(log.skipped_lines, 1u);  // </div>
  ASSERT_EQ(log.entries.size(), 5u);

  EXPECT_EQ(log.entries[0].direction, Direction::FromDevice);
  EXPECT_EQ(log.entries[0].bytes, bytes_of("RESETBE6F"));
  EXPECT_DOUBLE_EQ(*log.entries[0].t_s, 14 * 3600.0 + 38 * 60.0 + 33.0);
  EXPECT_EQ(log.entries[0].line, 1u);

  EXPECT_EQ(log.entries[1].direction, Direction::ToDevice);
  EXPECT_EQ(log.entries[1].bytes, bytes_of("INIT "));  // the blank is part of the command

  EXPECT_EQ(log.entries[2].bytes, bytes_of("Aurora Control Firmware\nNDI S/N: A3-X0114\n01A8"));
  EXPECT_EQ(log.entries[2].line, 5u);

  EXPECT_EQ(log.entries[3].direction, Direction::ToDevice);
  EXPECT_EQ(log.entries[3].bytes, bytes_of("GX:C60B"));
  EXPECT_FALSE(log.entries[3].t_s.has_value());
  EXPECT_EQ(log.entries[4].bytes, bytes_of("MISSING\n8087"));
}

// ---------------------------------------------------------------------------------------
// sent-recv

TEST(CaptureLogSentRecv, ContinuationLinesCaretMAndEmptySends) {
  const CaptureLog log = parse_ok(
      "<div class=\"moz-text-flowed\" style=\"font-family: -moz-fixed\">recv:0001 = RESETBE6F\n"
      "sent:0002 = COMM:500000048^M\n"
      "recv:0004 = Port 1:\n"
      "7700300-002.004 \n"
      "85E0^M\n"
      "sent:1019 = \n"
      "</div>\n");
  EXPECT_EQ(log.format, "sent-recv");
  EXPECT_EQ(log.skipped_lines, 1u);
  ASSERT_EQ(log.entries.size(), 4u);
  EXPECT_EQ(log.entries[0].direction, Direction::FromDevice);
  EXPECT_EQ(log.entries[0].bytes, bytes_of("RESETBE6F"));
  EXPECT_FALSE(log.entries[0].t_s.has_value());
  EXPECT_EQ(log.entries[1].direction, Direction::ToDevice);
  EXPECT_EQ(log.entries[1].bytes, bytes_of("COMM:500000048\r"));
  EXPECT_EQ(log.entries[2].bytes, bytes_of("Port 1:\n7700300-002.004 \n85E0\r"));
  EXPECT_EQ(log.entries[2].line, 3u);
  EXPECT_TRUE(log.entries[3].bytes.empty());
}

// ---------------------------------------------------------------------------------------
// Errors

TEST(CaptureLogErrors, TextInNoFormat) {
  for (const std::string_view text : {"", "\n\n", "hello\nworld\n", "<div>\n</div>\n"}) {
    const Error e = parse_error(text);
    EXPECT_EQ(e.code, ErrorCode::Parse);
    EXPECT_THAT(e.message, HasSubstr("test.txt: no line is an entry"));
  }
}

TEST(CaptureLogErrors, MissingFileIsNotFound) {
  const auto log = read_capture_log("/nonexistent/hybridtrack/capture.txt");
  ASSERT_FALSE(log.has_value());
  EXPECT_EQ(log.error().code, ErrorCode::NotFound);
  EXPECT_THAT(log.error().message, HasSubstr("/nonexistent/hybridtrack/capture.txt"));
}

TEST(CaptureLogErrors, DirectoryIsIo) {
  const auto log = read_capture_log(std::filesystem::temp_directory_path());
  ASSERT_FALSE(log.has_value());
  EXPECT_EQ(log.error().code, ErrorCode::Io);
}

// ---------------------------------------------------------------------------------------
// The real IGSTK captures; skipped when the folder is absent.

class CaptureLogRealData : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!std::filesystem::is_directory(kIgstkCaptures)) GTEST_SKIP() << "no real data in " << kIgstkCaptures;
  }
  CaptureLog read(std::string_view name) {
    auto log = read_capture_log(kIgstkCaptures / name);
    EXPECT_TRUE(log.has_value()) << (log ? "" : log.error().message);
    return log ? *log : CaptureLog{};
  }
};

struct LogFigures {
  std::string_view file;
  std::string_view format;
  std::size_t entries;
  std::size_t to_device;
};

// Entry counts from the logs' marker lines (grep), one per entry.
constexpr std::array<LogFigures, 9> kExpected{{
    {"flockofbirds_stream_03_21_2006.txt", "igstk-serial", 27, 14},
    {"flockofbirds_stream_05_31_2006.txt", "igstk-serial", 30, 13},
    {"flockofbirds_stream_06_06_2006.txt", "igstk-serial", 78, 43},
    {"aurora_stream_09_28_2005.txt", "igstk-serial", 181, 90},
    {"aurora_stream_multichan_11_11_2005.txt", "igstk-serial", 114, 56},
    {"polaris_stream_08_31_2005_NDICommandInterpreter.txt", "igstk-serial", 852, 350},
    {"aurora_stream_03_30_2005_1.txt", "ndi-sample", 2186, 1092},
    {"aurora_stream_03_30_2005_2.txt", "sent-recv", 2038, 1020},
    {"polaris_stream_03_31_2005_1.txt", "sent-recv", 2040, 1021},
}};

TEST_F(CaptureLogRealData, EveryStreamFileParsesInOrder) {
  std::size_t files = 0;
  for (const auto& item : std::filesystem::directory_iterator(kIgstkCaptures)) {
    const std::string name = item.path().filename().string();
    if (name.find("_stream_") == std::string::npos || item.path().extension() != ".txt") continue;
    SCOPED_TRACE(name);
    ++files;
    const CaptureLog log = read(name);
    ASSERT_FALSE(log.entries.empty());
    EXPECT_TRUE(std::ranges::is_sorted(log.entries, std::less<>{}, &CaptureEntry::line));
    EXPECT_TRUE(std::ranges::adjacent_find(log.entries, std::ranges::equal_to{}, &CaptureEntry::line) ==
                log.entries.end());
    EXPECT_TRUE(std::ranges::any_of(log.entries, [](const auto& e) { return e.direction == Direction::ToDevice; }));
    EXPECT_TRUE(std::ranges::any_of(log.entries, [](const auto& e) { return e.direction == Direction::FromDevice; }));
    if (log.format == "igstk-serial") {
      EXPECT_TRUE(std::ranges::all_of(log.entries, [](const auto& e) { return e.t_s.has_value(); }));
    }
    for (const LogFigures& x : kExpected) {
      if (x.file != name) continue;
      EXPECT_EQ(log.format, x.format);
      EXPECT_EQ(log.entries.size(), x.entries);
      EXPECT_EQ(std::ranges::count(log.entries, Direction::ToDevice, &CaptureEntry::direction),
                static_cast<std::ptrdiff_t>(x.to_device));
    }
  }
  EXPECT_EQ(files, 10u);  // 3 Flock of Birds, 4 Aurora, 3 Polaris
}

TEST_F(CaptureLogRealData, FlockOfBirdsLogContent) {
  const CaptureLog log = read("flockofbirds_stream_03_21_2006.txt");
  ASSERT_EQ(log.entries.size(), 27u);
  EXPECT_EQ(log.skipped_lines, 1u);
  const CaptureEntry& first = log.entries.front();
  EXPECT_EQ(first.direction, Direction::ToDevice);
  EXPECT_THAT(first.bytes, ElementsAre('O', 0x01));
  EXPECT_EQ(first.line, 3u);
  EXPECT_DOUBLE_EQ(*first.t_s, 24431916642.051052);
  const CaptureEntry& last = log.entries.back();
  EXPECT_EQ(last.direction, Direction::FromDevice);
  EXPECT_EQ(last.line, 29u);
  ASSERT_EQ(last.bytes.size(), 14u);
  EXPECT_EQ(last.bytes[0], 0x96);  // the phasing byte
}

TEST_F(CaptureLogRealData, NdiRepliesKeepTheirLineBreaks) {
  // The same VER reply shape in two formats: LF between lines; CR only where the log shows it.
  const CaptureLog sample = read("aurora_stream_03_30_2005_1.txt");
  const CaptureLog serial = read("aurora_stream_multichan_11_11_2005.txt");
  const auto find_reply_after = [](const CaptureLog& log, std::string_view command) -> const CaptureEntry* {
    for (std::size_t i = 0; i + 1 < log.entries.size(); ++i) {
      const auto& b = log.entries[i].bytes;
      if (std::string_view(reinterpret_cast<const char*>(b.data()), b.size()).starts_with(command)) {
        return &log.entries[i + 1];
      }
    }
    return nullptr;
  };
  const CaptureEntry* a = find_reply_after(sample, "VER 0");
  const CaptureEntry* b = find_reply_after(serial, "VER:065EE");
  ASSERT_NE(a, nullptr);
  ASSERT_NE(b, nullptr);
  EXPECT_EQ(std::ranges::count(a->bytes, '\n'), 6);
  EXPECT_EQ(std::ranges::count(b->bytes, '\n'), 6);
  const std::string_view text_a(reinterpret_cast<const char*>(a->bytes.data()), a->bytes.size());
  EXPECT_TRUE(text_a.starts_with("Aurora Control Firmware\nNDI S/N: A3-X0114\n")) << text_a;
  EXPECT_TRUE(text_a.ends_with("\n01A8")) << text_a;  // no CR: this log does not show it
  EXPECT_EQ(b->bytes.back(), '\r');                   // \x0D in the igstk-serial log
}

}  // namespace
}  // namespace hybridtrack::devices
