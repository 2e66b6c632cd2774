#include "hybridtrack/io/plus_sequence.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <initializer_list>
#include <string>
#include <string_view>

#include "hybridtrack/io/text_file.hpp"

namespace hybridtrack::io {
namespace {

using ::testing::HasSubstr;
using namespace std::string_literals;

/// Joins lines with `eol` after each one.
std::string join(std::initializer_list<std::string_view> lines, std::string_view eol = "\n") {
  std::string out;
  for (const auto line : lines) {
    out += line;
    out += eol;
  }
  return out;
}

/// Two frames of StylusToTracker: a translation, then a 90 degree turn about z.
const std::string kSmall = join({
    "ObjectType = Image",
    "NDims = 3",
    "DimSize = 0 0 2",
    "Seq_Frame0000_StylusToTrackerTransform = 1 0 0 10  0 1 0 20  0 0 1 30  0 0 0 1",
    "Seq_Frame0000_StylusToTrackerTransformStatus = OK",
    "Seq_Frame0000_Timestamp = 1.5",
    "Seq_Frame0001_StylusToTrackerTransform = 0 -1 0 1  1 0 0 2  0 0 1 3  0 0 0 1",
    "Seq_Frame0001_StylusToTrackerTransformStatus = MISSING",
    "Seq_Frame0001_Timestamp = 2.25",
    "ElementDataFile = LOCAL",
});

constexpr std::string_view kIdentity = "1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1";

SequenceFile parse_ok(std::string_view text) {
  auto file = parse_sequence(text, "test.igs.mha");
  EXPECT_TRUE(file.has_value()) << (file ? "" : file.error().message);
  return file ? *file : SequenceFile{};
}

Error parse_error(std::string_view text) {
  auto file = parse_sequence(text, "test.igs.mha");
  EXPECT_FALSE(file.has_value()) << "parsed although an error was expected:\n" << text;
  return file ? Error{} : file.error();
}

/// The samples of one transform of a frame text built from `frame_lines` after a minimal header.
std::vector<SequenceTransform> extract_ok(std::initializer_list<std::string_view> frame_lines, std::string_view name) {
  std::string text = "ObjectType = Image\n";
  for (const auto line : frame_lines) text += std::string(line) + "\n";
  text += "ElementDataFile = LOCAL\n";
  const SequenceFile file = parse_ok(text);
  auto samples = extract_transform(file, name);
  EXPECT_TRUE(samples.has_value()) << (samples ? "" : samples.error().message);
  return samples ? *samples : std::vector<SequenceTransform>{};
}

// ---------------------------------------------------------------------------------------
// parse_sequence

TEST(SequenceParse, SmallTextKnownValues) {
  const SequenceFile file = parse_ok(kSmall);
  EXPECT_EQ(file.source_name, "test.igs.mha");
  ASSERT_EQ(file.header.size(), 4u);
  EXPECT_EQ(file.header[0], (std::pair<std::string, std::string>{"ObjectType", "Image"}));
  EXPECT_EQ(file.header[2], (std::pair<std::string, std::string>{"DimSize", "0 0 2"}));
  EXPECT_EQ(file.header[3], (std::pair<std::string, std::string>{"ElementDataFile", "LOCAL"}));
  EXPECT_EQ(file.header_value("NDims"), "3");
  EXPECT_FALSE(file.header_value("ndims").has_value());

  ASSERT_EQ(file.frames.size(), 2u);
  EXPECT_EQ(file.frames[0].index, 0u);
  EXPECT_EQ(file.frames[1].index, 1u);
  ASSERT_EQ(file.frames[1].fields.size(), 3u);
  EXPECT_EQ(file.frames[1].fields[0].first, "StylusToTrackerTransform");
  EXPECT_EQ(file.frames[1].fields[0].second, "0 -1 0 1  1 0 0 2  0 0 1 3  0 0 0 1");
  EXPECT_EQ(file.frames[1].fields[1].first, "StylusToTrackerTransformStatus");
  EXPECT_EQ(file.frames[1].fields[2].first, "Timestamp");
  EXPECT_EQ(file.frames[1].field("Timestamp"), "2.25");
  EXPECT_EQ(file.frames[1].field("StylusToTrackerTransformStatus"), "MISSING");
  EXPECT_FALSE(file.frames[1].field("ImageStatus").has_value());
  EXPECT_EQ(file.transform_names(), (std::vector<std::string>{"StylusToTracker"}));
}

TEST(SequenceParse, CrlfAndTrailingBlanksGiveTheSameFile) {
  std::string crlf;
  for (std::size_t pos = 0; pos < kSmall.size();) {
    const auto nl = kSmall.find('\n', pos);
    crlf += kSmall.substr(pos, nl - pos) + "  \t\r\n";  // trailing blanks, then CRLF
    pos = nl + 1;
  }
  const SequenceFile lf = parse_ok(kSmall);
  const SequenceFile dos = parse_ok(crlf);
  EXPECT_EQ(dos.header, lf.header);
  EXPECT_EQ(dos.frames, lf.frames);
  ASSERT_EQ(dos.frames.size(), 2u);
  EXPECT_EQ(dos.frames[0].field("StylusToTrackerTransformStatus"), "OK");
  EXPECT_EQ(dos.header_value("ElementDataFile"), "LOCAL");
}

TEST(SequenceParse, FramesAreSortedByIndexAndMayInterleave) {
  const SequenceFile file = parse_ok(join({
      "Seq_Frame0002_Timestamp = 3",
      "Seq_Frame0000_Timestamp = 1",
      "DimSize = 0 0 3",
      "Seq_Frame0002_FrameNumber = 7",
      "Seq_Frame12345_Timestamp = 9",
      "ElementDataFile = LOCAL",
  }));
  ASSERT_EQ(file.frames.size(), 3u);
  EXPECT_EQ(file.frames[0].index, 0u);
  EXPECT_EQ(file.frames[1].index, 2u);
  EXPECT_EQ(file.frames[2].index, 12345u);
  EXPECT_EQ(file.frames[1].fields.size(), 2u);
  EXPECT_EQ(file.frames[1].field("FrameNumber"), "7");
  ASSERT_EQ(file.header.size(), 2u);
  EXPECT_EQ(file.header[0].first, "DimSize");
}

TEST(SequenceParse, NothingAfterElementDataFileIsRead) {
  std::string text = kSmall;
  text += "\x00\x01\x02 binary without equals sign\n"s;
  text += "Seq_Frame0005_Timestamp = 1\nTrailingKey = 1\n";
  const SequenceFile file = parse_ok(text);
  EXPECT_EQ(file.frames.size(), 2u);
  EXPECT_FALSE(file.header_value("TrailingKey").has_value());
  ASSERT_FALSE(file.header.empty());
  EXPECT_EQ(file.header.back().first, "ElementDataFile");
}

TEST(SequenceParse, ElementDataFileMayNameAFile) {
  const SequenceFile file = parse_ok("ObjectType = Image\nElementDataFile = pixels.raw\nnot a key\n");
  EXPECT_EQ(file.header_value("ElementDataFile"), "pixels.raw");
}

TEST(SequenceParse, HeaderOnlyTextIsAcceptedWhenItEndsWithALineBreak) {
  const SequenceFile file = parse_ok("ObjectType = Image\nSeq_Frame0000_Timestamp = 1\n\n");
  EXPECT_EQ(file.frames.size(), 1u);
  EXPECT_FALSE(file.header_value("ElementDataFile").has_value());

  // Cut inside a value: the line parses, but the text does not end cleanly.
  const Error truncated = parse_error("ObjectType = Image\nSeq_Frame0000_Timestamp = 1\nSeq_Frame0001_Timestamp = 2.2");
  EXPECT_EQ(truncated.code, ErrorCode::Parse);
  EXPECT_THAT(truncated.message, HasSubstr("test.igs.mha: line 3:"));
  EXPECT_THAT(truncated.message, HasSubstr("truncated"));
  // Cut inside a key.
  const Error cut_key = parse_error("ObjectType = Image\nSeq_Frame0000_Timestamp = 1\nSeq_Frame0001_Time");
  EXPECT_THAT(cut_key.message, HasSubstr("test.igs.mha: line 3:"));
  EXPECT_THAT(cut_key.message, HasSubstr("truncated"));
  // A line without '=' that is not the last one is no sign of truncation.
  EXPECT_THAT(parse_error("A = 1\nbroken\nB = 2\n").message, testing::Not(HasSubstr("truncated")));

  const Error empty = parse_error("");
  EXPECT_EQ(empty.code, ErrorCode::Parse);
  EXPECT_THAT(empty.message, HasSubstr("empty"));
  EXPECT_EQ(parse_error(" \n\r\n").code, ErrorCode::Parse);
}

TEST(SequenceParse, LineWithoutEqualsNamesLineNumberAndQuotesIt) {
  const Error e = parse_error("ObjectType = Image\r\nNDims = 3\r\n\r\nDimSize 0 0 1\r\nElementDataFile = LOCAL\r\n");
  EXPECT_EQ(e.code, ErrorCode::Parse);
  EXPECT_THAT(e.message, HasSubstr("test.igs.mha: line 4:"));
  EXPECT_THAT(e.message, HasSubstr("'DimSize 0 0 1'"));
  EXPECT_THAT(e.message, testing::Not(HasSubstr("failed")));
}

TEST(SequenceParse, LongOrBinaryBadLineIsQuotedTruncated) {
  const Error e = parse_error("ObjectType = Image\n" + std::string(500, 'x') + "\n");
  EXPECT_THAT(e.message, HasSubstr("line 2:"));
  EXPECT_THAT(e.message, HasSubstr("..."));
  EXPECT_LT(e.message.size(), 200u);

  const Error binary = parse_error("A = 1\n\x01\x7f\xff\n"s);
  EXPECT_THAT(binary.message, HasSubstr("line 2:"));
  EXPECT_THAT(binary.message, HasSubstr("\\x01\\x7f\\xff"));
}

TEST(SequenceParse, EmptyKeyIsAnError) {
  const Error e = parse_error("ObjectType = Image\n = 3\n");
  EXPECT_EQ(e.code, ErrorCode::Parse);
  EXPECT_THAT(e.message, HasSubstr("line 2:"));
  EXPECT_THAT(e.message, HasSubstr("empty key"));
}

TEST(SequenceParse, FrameIndexThatIsNotANumber) {
  const Error e = parse_error("ObjectType = Image\nSeq_Frame0000_Timestamp = 1\nSeq_FrameAB12_Timestamp = 2\n");
  EXPECT_EQ(e.code, ErrorCode::Parse);
  EXPECT_THAT(e.message, HasSubstr("line 3:"));
  EXPECT_THAT(e.message, HasSubstr("frame index 'AB12'"));

  const Error no_field = parse_error("Seq_Frame0001Timestamp = 2\n");
  EXPECT_THAT(no_field.message, HasSubstr("line 1:"));
  EXPECT_THAT(no_field.message, HasSubstr("'Seq_Frame0001Timestamp'"));

  const Error empty_field = parse_error("A = 1\nSeq_Frame0001_ = 2\n");
  EXPECT_THAT(empty_field.message, HasSubstr("line 2:"));
  EXPECT_THAT(empty_field.message, HasSubstr("empty field name"));

  const Error no_index = parse_error("Seq_Frame_Timestamp = 2\n");
  EXPECT_THAT(no_index.message, HasSubstr("frame index ''"));
}

TEST(SequenceParse, AbsurdFrameIndexIsRejectedWithoutAllocating) {
  const Error e = parse_error("A = 1\nB = 2\nSeq_Frame10000001_Timestamp = 2\n");
  EXPECT_EQ(e.code, ErrorCode::Parse);
  EXPECT_THAT(e.message, HasSubstr("line 3:"));
  EXPECT_THAT(e.message, HasSubstr("10000001"));
  EXPECT_THAT(e.message, HasSubstr("limit"));

  const Error overflow = parse_error("Seq_Frame" + std::string(40, '9') + "_Timestamp = 2\n");
  EXPECT_THAT(overflow.message, HasSubstr("limit"));

  // The limit itself is fine and gives one frame, not ten million.
  const SequenceFile file = parse_ok("Seq_Frame10000000_Timestamp = 2\n");
  ASSERT_EQ(file.frames.size(), 1u);
  EXPECT_EQ(file.frames[0].index, kMaxSequenceFrameIndex);
}

TEST(SequenceParse, RepeatedFieldInAFrameNamesBothLines) {
  const Error e = parse_error(join({
      "ObjectType = Image",
      "Seq_Frame0001_Timestamp = 1",
      "Seq_Frame0001_FrameNumber = 3",
      "Seq_Frame0002_Timestamp = 1",
      "Seq_Frame1_Timestamp = 2",  // the same frame written with fewer digits
  }));
  EXPECT_EQ(e.code, ErrorCode::Parse);
  EXPECT_THAT(e.message, HasSubstr("test.igs.mha: line 5:"));
  EXPECT_THAT(e.message, HasSubstr("'Timestamp' of frame 1"));
  EXPECT_THAT(e.message, HasSubstr("first on line 2"));
}

TEST(SequenceParse, RepeatedHeaderKeyNamesBothLines) {
  const Error e = parse_error("ObjectType = Image\nDimSize = 0 0 1\nNDims = 3\nDimSize = 0 0 2\n");
  EXPECT_EQ(e.code, ErrorCode::Parse);
  EXPECT_THAT(e.message, HasSubstr("line 4:"));
  EXPECT_THAT(e.message, HasSubstr("'DimSize'"));
  EXPECT_THAT(e.message, HasSubstr("first on line 2"));
}

// ---------------------------------------------------------------------------------------
// read_sequence_file

class SequenceReadFile : public ::testing::Test {
 protected:
  void SetUp() override {
    const std::string test_name = ::testing::UnitTest::GetInstance()->current_test_info()->name();
    dir_ = std::filesystem::temp_directory_path() / ("hybridtrack_plus_sequence_" + test_name);
    std::filesystem::create_directories(dir_);
  }
  void TearDown() override {
    std::error_code ec;
    std::filesystem::remove_all(dir_, ec);
  }
  std::filesystem::path write(const std::string& name, std::string_view bytes) {
    auto path = dir_ / name;
    std::ofstream out(path, std::ios::binary);
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    return path;
  }
  std::filesystem::path dir_;
};

TEST_F(SequenceReadFile, ReadsHeaderAndIgnoresBinaryPixels) {
  std::string bytes = kSmall;
  bytes += "\x78\x9c\x00\xff\r\n\x01 = \x02\n"s;
  bytes += std::string(1000, '\0');
  const auto path = write("pixels.igs.mha", bytes);
  auto file = read_sequence_file(path);
  ASSERT_TRUE(file.has_value()) << file.error().message;
  EXPECT_EQ(file->source_name, path.string());
  EXPECT_EQ(file->frames, parse_ok(kSmall).frames);
  EXPECT_EQ(file->header, parse_ok(kSmall).header);
}

TEST_F(SequenceReadFile, ErrorsNameThePath) {
  const auto path = write("bad.igs.mha", "ObjectType = Image\nbroken line\n");
  auto file = read_sequence_file(path);
  ASSERT_FALSE(file.has_value());
  EXPECT_EQ(file.error().code, ErrorCode::Parse);
  EXPECT_THAT(file.error().message, HasSubstr(path.string() + ": line 2:"));

  const auto truncated = write("cut.igs.mha", "ObjectType = Image\nSeq_Frame0000_Time");
  ASSERT_FALSE(read_sequence_file(truncated).has_value());
  EXPECT_THAT(read_sequence_file(truncated).error().message, HasSubstr("truncated"));
}

TEST_F(SequenceReadFile, WriteThenReadBack) {
  const SequenceFile original = parse_ok(kSmall);
  const auto path = dir_ / "written.igs.mha";
  auto written = write_sequence_file(path, original);
  ASSERT_TRUE(written.has_value()) << written.error().message;
  auto back = read_sequence_file(path);
  ASSERT_TRUE(back.has_value()) << back.error().message;
  EXPECT_EQ(back->frames, original.frames);

  auto bad = write_sequence_file(dir_ / "no_such_folder" / "x.igs.mha", original);
  ASSERT_FALSE(bad.has_value());
  EXPECT_EQ(bad.error().code, ErrorCode::Io);
  EXPECT_THAT(bad.error().message, HasSubstr("x.igs.mha"));
}

TEST_F(SequenceReadFile, UnreadablePathIsAnIoError) {
  const auto missing = dir_ / "absent.igs.mha";
  auto file = read_sequence_file(missing);
  ASSERT_FALSE(file.has_value());
  EXPECT_EQ(file.error().code, ErrorCode::Io);
  EXPECT_THAT(file.error().message, HasSubstr("absent.igs.mha"));

  auto directory = read_sequence_file(dir_);
  ASSERT_FALSE(directory.has_value());
  EXPECT_EQ(directory.error().code, ErrorCode::Io);
}

// ---------------------------------------------------------------------------------------
// extract_transform

TEST(SequenceExtract, SmallTextKnownValues) {
  const SequenceFile file = parse_ok(kSmall);
  auto samples = extract_transform(file, "StylusToTracker");
  ASSERT_TRUE(samples.has_value()) << samples.error().message;
  ASSERT_EQ(samples->size(), 2u);

  const SequenceTransform& first = (*samples)[0];
  EXPECT_EQ(first.frame_index, 0u);
  EXPECT_DOUBLE_EQ(first.timestamp_s, 1.5);
  EXPECT_EQ(first.status, TrackingStatus::Ok);
  EXPECT_TRUE(first.status_present);
  ASSERT_TRUE(first.T_to_from.has_value());
  EXPECT_TRUE(first.T_to_from->translation().isApprox(Eigen::Vector3d(10, 20, 30)));
  EXPECT_NEAR(first.T_to_from->rotation().angularDistance(Eigen::Quaterniond::Identity()), 0.0, 1e-12);

  const SequenceTransform& second = (*samples)[1];
  EXPECT_EQ(second.frame_index, 1u);
  EXPECT_DOUBLE_EQ(second.timestamp_s, 2.25);
  EXPECT_EQ(second.status, TrackingStatus::Missing);
  ASSERT_TRUE(second.T_to_from.has_value());  // the matrix is rigid; the status says not to use it
  // Rows are row-major: x maps to +y, so p_tracker = R p_stylus + t.
  const Eigen::Vector3d p = *second.T_to_from * Eigen::Vector3d(1, 0, 0);
  EXPECT_TRUE(p.isApprox(Eigen::Vector3d(1, 3, 3), 1e-12)) << p.transpose();
}

TEST(SequenceExtract, StylusFieldWithoutTransformSuffix) {
  const SequenceFile file = parse_ok(join({
      "Seq_Frame0000_ProbeToTrackerTransform = 1 0 0 1 0 1 0 2 0 0 1 3 0 0 0 1",
      "Seq_Frame0000_ProbeToTrackerTransformStatus = OK",
      "Seq_Frame0000_Stylus = 1 0 0 5 0 1 0 6 0 0 1 7 0 0 0 1",
      "Seq_Frame0000_Timestamp = 4",
      "Seq_Frame0000_ImageStatus = OK",
      "Seq_Frame0001_Stylus = 1 0 0 8 0 1 0 9 0 0 1 10 0 0 0 1",
      "ElementDataFile = LOCAL",
  }));
  EXPECT_EQ(file.transform_names(), (std::vector<std::string>{"ProbeToTracker", "Stylus"}));

  auto stylus = extract_transform(file, "Stylus");
  ASSERT_TRUE(stylus.has_value()) << stylus.error().message;
  ASSERT_EQ(stylus->size(), 2u);
  EXPECT_EQ((*stylus)[0].status, TrackingStatus::Ok);
  EXPECT_FALSE((*stylus)[0].status_present);
  ASSERT_TRUE((*stylus)[1].T_to_from.has_value());
  EXPECT_TRUE((*stylus)[1].T_to_from->translation().isApprox(Eigen::Vector3d(8, 9, 10)));
  EXPECT_TRUE(std::isnan((*stylus)[1].timestamp_s));  // frame 1 has no Timestamp

  // Frames without the field are skipped; the full field name works too.
  auto probe = extract_transform(file, "ProbeToTracker");
  ASSERT_TRUE(probe.has_value());
  ASSERT_EQ(probe->size(), 1u);
  EXPECT_TRUE(probe->front().status_present);
  auto probe_full = extract_transform(file, "ProbeToTrackerTransform");
  ASSERT_TRUE(probe_full.has_value());
  EXPECT_EQ(probe_full->size(), 1u);
}

TEST(SequenceExtract, MissingStatusFieldMeansOkNotPresent) {
  const auto samples = extract_ok({"Seq_Frame0000_ReferenceToTrackerTransform = 1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"},
                                  "ReferenceToTracker");
  ASSERT_EQ(samples.size(), 1u);
  EXPECT_EQ(samples[0].status, TrackingStatus::Ok);
  EXPECT_FALSE(samples[0].status_present);
  EXPECT_TRUE(samples[0].T_to_from.has_value());
}

TEST(SequenceExtract, InvalidFrameKeepsItsStatus) {
  const auto samples = extract_ok({"Seq_Frame0006_ProbeToTrackerTransform = 1 0 0 4 0 1 0 5 0 0 1 6 0 0 0 1",
                                   "Seq_Frame0006_ProbeToTrackerTransformStatus = OK",
                                   "Seq_Frame0007_ProbeToTrackerTransform = 1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1 ",
                                   "Seq_Frame0007_ProbeToTrackerTransformStatus = INVALID"},
                                  "ProbeToTracker");
  ASSERT_EQ(samples.size(), 2u);
  EXPECT_EQ(samples[0].status, TrackingStatus::Ok);
  EXPECT_EQ(samples[1].frame_index, 7u);
  EXPECT_EQ(samples[1].status, TrackingStatus::Invalid);
  EXPECT_TRUE(samples[1].status_present);
  EXPECT_FALSE(is_usable(samples[1].status));
}

TEST(SequenceExtract, StatusTextMapping) {
  const std::array<std::pair<std::string_view, TrackingStatus>, 11> cases{{
      {"OK", TrackingStatus::Ok},
      {"ok", TrackingStatus::Ok},
      {"INVALID", TrackingStatus::Invalid},
      {"MISSING", TrackingStatus::Missing},
      {"OUT_OF_VIEW", TrackingStatus::Missing},
      {"OUT_OF_VOLUME", TrackingStatus::OutOfVolume},
      {"DISTORTED", TrackingStatus::Distorted},
      {"REQ_TIMEOUT", TrackingStatus::Invalid},
      {"OKAY", TrackingStatus::Invalid},
      {"O K", TrackingStatus::Invalid},
      {"", TrackingStatus::Invalid},
  }};
  for (const auto& [text, expected] : cases) {
    const std::string status_line = "Seq_Frame0000_ToolToTrackerTransformStatus = " + std::string(text);
    const auto samples =
        extract_ok({"Seq_Frame0000_ToolToTrackerTransform = 1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1", status_line},
                   "ToolToTracker");
    ASSERT_EQ(samples.size(), 1u) << text;
    EXPECT_EQ(samples[0].status, expected) << "status text '" << text << "'";
    EXPECT_TRUE(samples[0].status_present);
  }
}

TEST(SequenceExtract, ReflectionIsInvalidWithoutPose) {
  const auto samples = extract_ok({"Seq_Frame0000_StylusToTrackerTransform = 1 0 0 1 0 1 0 2 0 0 -1 3 0 0 0 1",
                                   "Seq_Frame0000_StylusToTrackerTransformStatus = OK"},
                                  "StylusToTracker");
  ASSERT_EQ(samples.size(), 1u);
  EXPECT_EQ(samples[0].status, TrackingStatus::Invalid);
  EXPECT_FALSE(samples[0].T_to_from.has_value());
  EXPECT_TRUE(samples[0].status_present);
}

TEST(SequenceExtract, NonRigidMatricesAreInvalidWithoutPose) {
  const auto samples = extract_ok(
      {"Seq_Frame0000_ToolTransform = 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0",
       "Seq_Frame0001_ToolTransform = 2 0 0 0 0 2 0 0 0 0 2 0 0 0 0 1",
       "Seq_Frame0002_ToolTransform = 1 0 0 0 0 1 0 0 0 0 1 0 0 0 0.5 1",
       "Seq_Frame0003_ToolTransform = 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0",
       "Seq_Frame0003_ToolTransformStatus = MISSING",
       // 4-decimal rotation (about 30 deg about z): within the text tolerance
       "Seq_Frame0004_ToolTransform = 0.8660 -0.5000 0 1  0.5000 0.8660 0 2  0 0 1 3  0 0 0 1"},
      "Tool");
  ASSERT_EQ(samples.size(), 5u);
  for (std::size_t i = 0; i < 3; ++i) {
    EXPECT_EQ(samples[i].status, TrackingStatus::Invalid) << "frame " << i;
    EXPECT_FALSE(samples[i].T_to_from.has_value()) << "frame " << i;
  }
  EXPECT_EQ(samples[3].status, TrackingStatus::Missing);  // the reason given by the file is kept
  EXPECT_FALSE(samples[3].T_to_from.has_value());
  EXPECT_EQ(samples[4].status, TrackingStatus::Ok);
  ASSERT_TRUE(samples[4].T_to_from.has_value());
  EXPECT_NEAR(rad_to_deg(samples[4].T_to_from->rotation_vector().z()), 30.0, 0.01);
}

TEST(SequenceExtract, GarbageMatrixTextIsAParseErrorNamingFrameAndField) {
  struct Case {
    std::string_view value;
    std::string_view expected;
  };
  const std::array<Case, 4> cases{{
      {"1 0 0 0 0 1 0 0 0 0 1 0 0 0 0", "15 numbers"},
      {"1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1 0", "17 numbers"},
      {"1 0 0 0 0 nan 0 0 0 0 1 0 0 0 0 1", "'nan'"},
      {"1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1x", "'1x'"},
  }};
  for (const auto& c : cases) {
    const SequenceFile file = parse_ok("Seq_Frame0000_ToolTransform = " + std::string(kIdentity) +
                                       "\nSeq_Frame0003_ToolTransform = " + std::string(c.value) +
                                       "\nElementDataFile = LOCAL\n");
    auto samples = extract_transform(file, "Tool");
    ASSERT_FALSE(samples.has_value()) << c.value;
    EXPECT_EQ(samples.error().code, ErrorCode::Parse);
    EXPECT_THAT(samples.error().message, HasSubstr("test.igs.mha: frame 3, field 'ToolTransform'"));
    EXPECT_THAT(samples.error().message, HasSubstr(c.expected));
  }
}

TEST(SequenceExtract, GarbageTimestampIsAParseError) {
  const SequenceFile file = parse_ok("Seq_Frame0002_ToolTransform = " + std::string(kIdentity) +
                                     "\nSeq_Frame0002_Timestamp = 12:30\nElementDataFile = LOCAL\n");
  auto samples = extract_transform(file, "Tool");
  ASSERT_FALSE(samples.has_value());
  EXPECT_EQ(samples.error().code, ErrorCode::Parse);
  EXPECT_THAT(samples.error().message, HasSubstr("frame 2, field 'Timestamp'"));
  EXPECT_THAT(samples.error().message, HasSubstr("'12:30'"));
}

TEST(SequenceExtract, UnknownOrEmptyName) {
  const SequenceFile file = parse_ok(kSmall);
  auto unknown = extract_transform(file, "ProbeToTracker");
  ASSERT_FALSE(unknown.has_value());
  EXPECT_EQ(unknown.error().code, ErrorCode::NotFound);
  EXPECT_THAT(unknown.error().message, HasSubstr("test.igs.mha: no transform named 'ProbeToTracker'"));
  EXPECT_THAT(unknown.error().message, HasSubstr("transforms: StylusToTracker"));

  auto empty = extract_transform(file, "");
  ASSERT_FALSE(empty.has_value());
  EXPECT_EQ(empty.error().code, ErrorCode::InvalidArgument);
}

// ---------------------------------------------------------------------------------------
// format_sequence

TEST(SequenceFormat, RoundTripKeepsFramesAndFieldsExactly) {
  SequenceFile file;
  file.header = {{"CustomFrameFieldNames", "ToolToTrackerTransform Timestamp"},
                 {"ElementType", "MET_OTHER"},
                 {"CompressedData", "True"},
                 {"CompressedDataSize", "321"},
                 {"DimSize", "1 1 500"},
                 {"ElementDataFile", "pixels.raw"}};
  file.frames = {
      {2, {{"ToolToTrackerTransform", "0 -1 0 1.25 1 0 0 -2 0 0 1 3e-05 -0 0 -0 1"}, {"Timestamp", "7415.679586"}}},
      {0, {{"Timestamp", "1"}, {"ToolToTrackerTransformStatus", "OUT_OF_VIEW"}, {"Note", "two  spaces inside"}}},
      {12345, {{"FrameNumber", "332203"}, {"Empty", ""}}},
  };
  const std::string text = format_sequence(file);
  const SequenceFile back = parse_ok(text);

  ASSERT_EQ(back.frames.size(), 3u);
  EXPECT_EQ(back.frames[0], file.frames[1]);
  EXPECT_EQ(back.frames[1], file.frames[0]);
  EXPECT_EQ(back.frames[2], file.frames[2]);

  EXPECT_TRUE(text.starts_with("ObjectType = Image\nNDims = 3\n")) << text;
  EXPECT_THAT(text, HasSubstr("\nSeq_Frame0000_Timestamp = 1\n"));
  EXPECT_THAT(text, HasSubstr("\nSeq_Frame12345_FrameNumber = 332203\n"));
  EXPECT_TRUE(text.ends_with("ElementDataFile = LOCAL\n")) << text;
  EXPECT_EQ(back.header_value("CustomFrameFieldNames"), "ToolToTrackerTransform Timestamp");
  EXPECT_EQ(back.header_value("ElementType"), "MET_OTHER");
  EXPECT_EQ(back.header_value("BinaryData"), "True");
  EXPECT_EQ(back.header_value("AnatomicalOrientation"), "RAI");
  // No pixel data is written, so the pixel description is replaced.
  EXPECT_EQ(back.header_value("CompressedData"), "False");
  EXPECT_FALSE(back.header_value("CompressedDataSize").has_value());
  EXPECT_EQ(back.header_value("DimSize"), "0 0 12346");
  ASSERT_FALSE(back.header.empty());
  EXPECT_EQ(back.header.back(), (std::pair<std::string, std::string>{"ElementDataFile", "LOCAL"}));

  // Formatting the parsed file again gives the same text.
  EXPECT_EQ(format_sequence(back), text);
}

TEST(SequenceFormat, RoundTripOfParsedText) {
  const SequenceFile file = parse_ok(kSmall);
  const SequenceFile back = parse_ok(format_sequence(file));
  EXPECT_EQ(back.frames, file.frames);
  EXPECT_EQ(back.header_value("DimSize"), "0 0 2");
  auto a = extract_transform(file, "StylusToTracker");
  auto b = extract_transform(back, "StylusToTracker");
  ASSERT_TRUE(a && b);
  ASSERT_EQ(a->size(), b->size());
  for (std::size_t i = 0; i < a->size(); ++i) {
    EXPECT_EQ((*a)[i].status, (*b)[i].status);
    ASSERT_TRUE((*a)[i].T_to_from && (*b)[i].T_to_from);
    EXPECT_TRUE((*a)[i].T_to_from->matrix().isApprox((*b)[i].T_to_from->matrix(), 0.0));
  }
}

TEST(SequenceFormat, EmptyFileAndLineBreaksStayParseable) {
  const SequenceFile empty = parse_ok(format_sequence(SequenceFile{}));
  EXPECT_TRUE(empty.frames.empty());
  EXPECT_EQ(empty.header_value("DimSize"), "0 0 0");

  SequenceFile file;
  file.header = {{"Comment", "line one\nline two"}};
  file.frames = {{0, {{"Bad=Name", "a\r\nb"}}}};
  const SequenceFile back = parse_ok(format_sequence(file));
  EXPECT_EQ(back.header_value("Comment"), "line one line two");
  ASSERT_EQ(back.frames.size(), 1u);
  EXPECT_EQ(back.frames[0].field("Bad_Name"), "a  b");
}

// ---------------------------------------------------------------------------------------
// Real PLUS recordings (PlusToolkit/PlusLibData); skipped when the folder is absent.

class SequenceRealData : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = std::filesystem::path(HYBRIDTRACK_REALDATA_DIR) / "pluslibdata" / "TestImages";
    if (!std::filesystem::is_directory(dir_)) GTEST_SKIP() << "no real data in " << dir_;
  }
  SequenceFile read(std::string_view name) {
    auto file = read_sequence_file(dir_ / name);
    EXPECT_TRUE(file.has_value()) << (file ? "" : file.error().message);
    return file ? *file : SequenceFile{};
  }
  std::filesystem::path dir_;
};

constexpr std::array<std::string_view, 5> kRealFiles{
    "EightLandmarkPointsTrackedForPhantomRegistration.igs.mha",
    "Prostate10_tracker.igs.mha",
    "ReferenceToRASCalibration.igs.mha",
    "TransformInterpolationTest.igs.mha",
    "WaterTankBottomTranslationTrackerBuffer-trimmed.igs.mha",
};

TEST_F(SequenceRealData, AllFilesParseAndEveryOkPoseIsARotation) {
  for (const auto name : kRealFiles) {
    SCOPED_TRACE(std::string(name));
    const SequenceFile file = read(name);
    ASSERT_FALSE(file.frames.empty());
    ASSERT_FALSE(file.header.empty());
    EXPECT_EQ(file.header.back().first, "ElementDataFile");
    EXPECT_EQ(file.header_value("ObjectType"), "Image");
    const auto names = file.transform_names();
    ASSERT_FALSE(names.empty());
    std::size_t ok_count = 0;
    for (const auto& transform : names) {
      auto samples = extract_transform(file, transform);
      ASSERT_TRUE(samples.has_value()) << samples.error().message;
      EXPECT_FALSE(samples->empty()) << transform;
      for (const auto& s : *samples) {
        if (s.status != TrackingStatus::Ok) continue;
        ++ok_count;
        ASSERT_TRUE(s.T_to_from.has_value()) << transform << " frame " << s.frame_index;
        const Eigen::Matrix3d R = s.T_to_from->rotation_matrix();
        EXPECT_LT((R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff(), 1e-9);
        EXPECT_NEAR(R.determinant(), 1.0, 1e-9);
        EXPECT_TRUE(std::isfinite(s.timestamp_s)) << transform << " frame " << s.frame_index;
      }
    }
    EXPECT_GT(ok_count, 0u);
    // Writing and reading back keeps every frame field.
    const SequenceFile back = parse_ok(format_sequence(file));
    EXPECT_EQ(back.frames, file.frames);
  }
}

TEST_F(SequenceRealData, EightLandmarkPointsHas1000FramesOfStylusAndReference) {
  const SequenceFile file = read("EightLandmarkPointsTrackedForPhantomRegistration.igs.mha");
  ASSERT_EQ(file.frames.size(), 1000u);
  EXPECT_EQ(file.frames.front().index, 0u);
  EXPECT_EQ(file.frames.back().index, 999u);
  EXPECT_EQ(file.header_value("DimSize"), "0 0 1000");  // written with trailing spaces
  EXPECT_EQ(file.transform_names(), (std::vector<std::string>{"ReferenceToTracker", "StylusToTracker"}));

  for (const std::string_view name : {"StylusToTracker", "ReferenceToTracker"}) {
    auto samples = extract_transform(file, name);
    ASSERT_TRUE(samples.has_value()) << samples.error().message;
    ASSERT_EQ(samples->size(), 1000u) << name;
    for (std::size_t i = 0; i < samples->size(); ++i) {
      const auto& s = (*samples)[i];
      EXPECT_EQ(s.frame_index, i);
      EXPECT_EQ(s.status, TrackingStatus::Ok) << name << " frame " << i;
      EXPECT_TRUE(s.status_present);
      if (i > 0) {
        EXPECT_GT(s.timestamp_s, (*samples)[i - 1].timestamp_s) << name << " frame " << i;
      }
    }
  }
  auto stylus = extract_transform(file, "StylusToTracker");
  ASSERT_TRUE(stylus.has_value());
  ASSERT_EQ(stylus->size(), 1000u);
  ASSERT_TRUE(stylus->front().T_to_from.has_value());
  EXPECT_DOUBLE_EQ(stylus->front().timestamp_s, 280.4611428572264);
  EXPECT_DOUBLE_EQ(stylus->back().timestamp_s, 347.0668714287492);
  const Eigen::Vector3d t0 = stylus->front().T_to_from->translation();
  EXPECT_DOUBLE_EQ(t0.x(), 315.55283203125);
  EXPECT_DOUBLE_EQ(t0.y(), 9.82265625);
  EXPECT_DOUBLE_EQ(t0.z(), -36.05361328125);
}

TEST_F(SequenceRealData, TransformInterpolationTestEdgeCases) {
  const auto path = dir_ / "TransformInterpolationTest.igs.mha";
  const SequenceFile file = read("TransformInterpolationTest.igs.mha");
  ASSERT_EQ(file.frames.size(), 500u);
  EXPECT_EQ(file.transform_names(), (std::vector<std::string>{"ProbeToTracker", "ReferenceToTracker", "Stylus"}));

  // Compressed pixel data follows ElementDataFile and is not parsed.
  EXPECT_EQ(file.header_value("CompressedData"), "True");
  EXPECT_EQ(file.header_value("CompressedDataSize"), "321");
  ASSERT_EQ(file.header.size(), 16u);
  EXPECT_EQ(file.header.back(), (std::pair<std::string, std::string>{"ElementDataFile", "LOCAL"}));
  auto raw = read_text_file(path);
  ASSERT_TRUE(raw.has_value());
  const auto header_end = raw->find("ElementDataFile = LOCAL\n");
  ASSERT_NE(header_end, std::string::npos);
  EXPECT_GT(raw->size(), header_end + 24 + 100) << "expected binary pixel data after the header";
  auto whole = parse_sequence(*raw, path.string());  // the whole file, binary tail included
  ASSERT_TRUE(whole.has_value()) << whole.error().message;
  EXPECT_EQ(whole->frames, file.frames);

  // One INVALID probe frame (frame 7; PLUS wrote the identity for it).
  auto probe = extract_transform(file, "ProbeToTracker");
  ASSERT_TRUE(probe.has_value()) << probe.error().message;
  ASSERT_EQ(probe->size(), 500u);
  std::vector<std::size_t> invalid;
  for (const auto& s : *probe) {
    EXPECT_TRUE(s.status_present);
    if (s.status != TrackingStatus::Ok) invalid.push_back(s.frame_index);
  }
  EXPECT_EQ(invalid, (std::vector<std::size_t>{7}));
  EXPECT_EQ((*probe)[7].status, TrackingStatus::Invalid);

  // ReferenceToTracker has no status field: Ok, status_present false.
  auto reference = extract_transform(file, "ReferenceToTracker");
  ASSERT_TRUE(reference.has_value()) << reference.error().message;
  ASSERT_EQ(reference->size(), 500u);
  for (const auto& s : *reference) {
    EXPECT_FALSE(s.status_present);
    EXPECT_EQ(s.status, TrackingStatus::Ok);
  }
  // A pitfall of the convention: in the INVALID frame 7 the reference is a placeholder
  // identity, yet without a status field it reads as Ok.
  ASSERT_TRUE((*reference)[7].T_to_from.has_value());
  EXPECT_TRUE((*reference)[7].T_to_from->matrix().isIdentity(0.0));
  ASSERT_TRUE((*reference)[6].T_to_from.has_value());
  EXPECT_FALSE((*reference)[6].T_to_from->matrix().isIdentity(1e-3));

  // `Stylus` without the Transform suffix and without status.
  auto stylus = extract_transform(file, "Stylus");
  ASSERT_TRUE(stylus.has_value()) << stylus.error().message;
  ASSERT_EQ(stylus->size(), 500u);
  EXPECT_FALSE(stylus->front().status_present);
  EXPECT_DOUBLE_EQ(stylus->front().timestamp_s, 1898165.1);
  ASSERT_TRUE((*stylus)[1].T_to_from.has_value());
  EXPECT_TRUE((*stylus)[1].T_to_from->translation().isApprox(Eigen::Vector3d(108.61, 394.414, 1507.33)));
}

TEST_F(SequenceRealData, ProstateHasHeaderKeysAfterFramesAndStatusWithTrailingSpace) {
  const SequenceFile file = read("Prostate10_tracker.igs.mha");
  ASSERT_EQ(file.frames.size(), 10u);
  EXPECT_EQ(file.header_value("DimSize"), "1 1 10");
  EXPECT_EQ(file.header_value("DefaultFrameTransformName"), "ToolToTrackerTransform");
  EXPECT_EQ(file.frames[0].field("ToolToTrackerTransformStatus"), "OK");
  auto tool = extract_transform(file, "ToolToTracker");
  ASSERT_TRUE(tool.has_value()) << tool.error().message;
  ASSERT_EQ(tool->size(), 10u);
  for (const auto& s : *tool) EXPECT_EQ(s.status, TrackingStatus::Ok);
  EXPECT_DOUBLE_EQ(tool->back().timestamp_s, 5.5);
}

TEST_F(SequenceRealData, WaterTankReadsThreeDigitExponents) {
  const SequenceFile file = read("WaterTankBottomTranslationTrackerBuffer-trimmed.igs.mha");
  ASSERT_EQ(file.frames.size(), 801u);
  auto stylus = extract_transform(file, "StylusToTracker");
  ASSERT_TRUE(stylus.has_value()) << stylus.error().message;
  ASSERT_EQ(stylus->size(), 801u);
  ASSERT_TRUE(stylus->front().T_to_from.has_value());
  // Row 3 starts with "2.84176e-005".
  EXPECT_NEAR(stylus->front().T_to_from->matrix()(2, 0), 2.84176e-5, 1e-4);
  EXPECT_EQ(stylus->front().status, TrackingStatus::Ok);
}

}  // namespace
}  // namespace hybridtrack::io
