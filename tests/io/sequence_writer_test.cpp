#include "hybridtrack/io/sequence_writer.hpp"

#include <fcntl.h>
#include <fmt/format.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <bit>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <limits>
#include <random>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "support/allocation_probe.hpp"
#include "hybridtrack/io/plus_sequence.hpp"
#include "hybridtrack/io/text_file.hpp"
#include "io/temp_dir.hpp"

namespace hybridtrack::io {
namespace {

using ::testing::HasSubstr;
using Header = std::vector<std::pair<std::string, std::string>>;

SequenceWriter create_ok(const std::filesystem::path& path, const Header& extra = {}) {
  auto writer = SequenceWriter::create(path, extra);
  EXPECT_TRUE(writer.has_value()) << (writer ? "" : writer.error().message);
  if (!writer) std::abort();
  return std::move(*writer);
}

SequenceFile read_sequence_ok(const std::filesystem::path& path) {
  auto file = read_sequence_file(path);
  EXPECT_TRUE(file.has_value()) << (file ? "" : file.error().message);
  return file ? *file : SequenceFile{};
}

/// The value of the DimSize line as written (untrimmed), or "" when absent.
std::string raw_dimsize_line(const std::filesystem::path& path) {
  auto text = read_text_file(path);
  if (!text) return {};
  const auto at = text->find("\nDimSize = ");
  if (at == std::string::npos) return {};
  return text->substr(at + 1, text->find('\n', at + 1) - at - 1);
}

/// The double a number's text reads back as (any double, inf and nan included).
double read_back(std::string_view text) {
  double value = 0.0;
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), value);
  EXPECT_TRUE(ec == std::errc{} && end == text.data() + text.size()) << "'" << text << "'";
  return value;
}

Pose test_pose(double k) {
  auto pose =
      Pose::from_rotation_vector(Eigen::Vector3d(0.1 * k, -0.2, 0.3 + 1e-3 * k), Eigen::Vector3d(k, 2 * k, -3 * k));
  EXPECT_TRUE(pose.has_value());
  return pose ? *pose : Pose{};
}

// ---------------------------------------------------------------------------------------

TEST(SequenceWriter, NewFileIsAValidSequenceWithoutFrames) {
  const testing::TempDir dir;
  const auto path = dir / "empty.igs.mha";
  SequenceWriter writer = create_ok(path, {{"HybridtrackRecording", "1"}, {"Comment", "two\nlines"}});
  EXPECT_EQ(writer.frames(), 0u);
  EXPECT_EQ(writer.flushed_frames(), 0u);
  EXPECT_EQ(writer.path(), path);

  const SequenceFile file = read_sequence_ok(path);
  EXPECT_TRUE(file.frames.empty());
  ASSERT_GE(file.header.size(), 14u);
  EXPECT_EQ(file.header.front(), (std::pair<std::string, std::string>{"ObjectType", "Image"}));
  EXPECT_EQ(file.header_value("CompressedData"), "False");
  EXPECT_EQ(file.header_value("Kinds"), "domain domain list");
  EXPECT_EQ(file.header_value("HybridtrackRecording"), "1");
  EXPECT_EQ(file.header_value("Comment"), "two lines");
  EXPECT_EQ(file.header_value("DimSize"), "0 0 0");
  EXPECT_EQ(file.header.back(), (std::pair<std::string, std::string>{"ElementDataFile", "LOCAL"}));
  // N is padded to 10 characters so that it is rewritten in place.
  EXPECT_EQ(raw_dimsize_line(path), "DimSize = 0 0 0         ");
  // The same fixed header as format_sequence writes.
  auto text = read_text_file(path);
  ASSERT_TRUE(text.has_value());
  const std::string formatted = format_sequence(SequenceFile{});
  EXPECT_EQ(text->substr(0, text->find("HybridtrackRecording")), formatted.substr(0, formatted.find("DimSize")));
}

TEST(SequenceWriter, EveryFlushGivesExactlyTheFlushedFrames) {
  const testing::TempDir dir;
  const auto path = dir / "flushes.igs.mha";
  SequenceWriter writer = create_ok(path);
  std::vector<SequenceFrame> expected;
  const auto add_frame = [&](std::size_t i) {
    writer.begin_frame();
    writer.add_field("ToolToTrackerTransformStatus", i % 3 == 0 ? "MISSING" : "OK");
    writer.add_number("Timestamp", 0.25 * static_cast<double>(i));
    writer.add_field("Note", "frame " + std::to_string(i));
    writer.end_frame();
    expected.push_back({i,
                        {{"ToolToTrackerTransformStatus", i % 3 == 0 ? "MISSING" : "OK"},
                         {"Timestamp", fmt::format("{}", 0.25 * static_cast<double>(i))},
                         {"Note", "frame " + std::to_string(i)}}});
  };

  std::size_t next = 0;
  std::size_t flushed = 0;
  const std::size_t batches[] = {1, 5, 0, 130, 2, 0, 1000};
  for (const std::size_t batch : batches) {
    for (std::size_t k = 0; k < batch; ++k) add_frame(next++);
    // A frame still open at the flush is not written, and does not disturb the others.
    writer.begin_frame();
    writer.add_field("Open", "not yet");
    EXPECT_EQ(read_sequence_ok(path).frames.size(), flushed) << "nothing new before the flush";
    auto result = writer.flush();
    ASSERT_TRUE(result.has_value()) << result.error().message;
    flushed = expected.size();
    EXPECT_EQ(writer.flushed_frames(), flushed);
    const SequenceFile file = read_sequence_ok(path);
    EXPECT_EQ(file.frames, expected) << "after " << expected.size() << " frames";
    EXPECT_EQ(file.header_value("DimSize"), fmt::format("0 0 {}", expected.size()));
    EXPECT_EQ(raw_dimsize_line(path).size(), 24u) << raw_dimsize_line(path);
    EXPECT_EQ(file.header.back().first, "ElementDataFile");
    // The open frame goes on: its field is kept and it ends at the next batch.
    writer.add_field("Timestamp", "-1");
    writer.end_frame();
    expected.push_back({next++, {{"Open", "not yet"}, {"Timestamp", "-1"}}});
  }
  auto closed = writer.close();
  ASSERT_TRUE(closed.has_value()) << closed.error().message;
  EXPECT_EQ(read_sequence_ok(path).frames, expected);
  EXPECT_EQ(read_sequence_ok(path).header_value("DimSize"), fmt::format("0 0 {}", expected.size()));
}

TEST(SequenceWriter, NumbersAreTheShortestTextThatReadsBackExactly) {
  const testing::TempDir dir;
  const auto path = dir / "numbers.igs.mha";
  const std::vector<double> values{0.0,
                                   -0.0,
                                   0.1,
                                   1.0 / 3.0,
                                   -2.5e-7,
                                   123456789.123456789,
                                   1e300,
                                   std::numeric_limits<double>::denorm_min(),
                                   std::numeric_limits<double>::max(),
                                   std::numeric_limits<double>::infinity(),
                                   -std::numeric_limits<double>::infinity(),
                                   std::numeric_limits<double>::quiet_NaN()};
  {
    SequenceWriter writer = create_ok(path);
    writer.begin_frame();
    for (std::size_t i = 0; i < values.size(); ++i) writer.add_number("V" + std::to_string(i), values[i]);
    writer.end_frame();
    ASSERT_TRUE(writer.close().has_value());
  }
  const SequenceFile file = read_sequence_ok(path);
  ASSERT_EQ(file.frames.size(), 1u);
  ASSERT_EQ(file.frames[0].fields.size(), values.size());
  for (std::size_t i = 0; i < values.size(); ++i) {
    const std::string& text = file.frames[0].fields[i].second;
    const double back = read_back(text);
    if (std::isnan(values[i])) {
      EXPECT_TRUE(std::isnan(back)) << text;
    } else {
      EXPECT_EQ(std::bit_cast<std::uint64_t>(back), std::bit_cast<std::uint64_t>(values[i])) << text;
    }
  }
  EXPECT_EQ(file.frames[0].field("V1"), "-0");
  EXPECT_EQ(file.frames[0].field("V2"), "0.1");  // shortest, not 0.10000000000000001
  EXPECT_EQ(file.frames[0].field("V6"), "1e+300");
  EXPECT_EQ(file.frames[0].field("V9"), "inf");
  EXPECT_EQ(file.frames[0].field("V10"), "-inf");
  EXPECT_EQ(file.frames[0].field("V11"), "nan");
}

TEST(SequenceWriter, MatrixIsRowMajorAndExact) {
  const testing::TempDir dir;
  const auto path = dir / "matrix.igs.mha";
  // 90 degrees about z: x maps to +y.
  auto quarter = Pose::from_rotation(Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitZ()).toRotationMatrix(),
                                     Eigen::Vector3d(10, 20, 30));
  ASSERT_TRUE(quarter.has_value());
  const Pose odd = test_pose(7.3);
  {
    SequenceWriter writer = create_ok(path);
    writer.begin_frame();
    writer.add_matrix("StylusToTrackerTransform", *quarter);
    writer.add_matrix("ProbeToTrackerTransform", odd);
    writer.end_frame();
    ASSERT_TRUE(writer.close().has_value());
  }
  const SequenceFile file = read_sequence_ok(path);
  ASSERT_EQ(file.frames.size(), 1u);
  // Row-major: the translation is the 4th, 8th and 12th number, the last row 0 0 0 1.
  const std::string stylus(*file.frames[0].field("StylusToTrackerTransform"));
  EXPECT_THAT(stylus, ::testing::MatchesRegex("[^ ]+ -1 0 10 1 [^ ]+ 0 20 0 0 1 30 0 0 0 1")) << stylus;
  auto stylus_samples = extract_transform(file, "StylusToTracker");
  ASSERT_TRUE(stylus_samples.has_value()) << stylus_samples.error().message;
  ASSERT_TRUE(stylus_samples->front().T_to_from.has_value());
  EXPECT_TRUE((*stylus_samples->front().T_to_from * Eigen::Vector3d(1, 0, 0)).isApprox(Eigen::Vector3d(10, 21, 30)));

  // Every entry reads back to the same double.
  const std::string probe(*file.frames[0].field("ProbeToTrackerTransform"));
  const Eigen::Matrix4d M = odd.matrix();
  std::size_t pos = 0;
  for (int k = 0; k < 16; ++k) {
    const auto end = std::min(probe.find(' ', pos), probe.size());
    EXPECT_EQ(read_back(std::string_view(probe).substr(pos, end - pos)), M(k / 4, k % 4)) << "entry " << k;
    pos = end + 1;
  }
  EXPECT_EQ(pos, probe.size() + 1) << "16 numbers: " << probe;
  EXPECT_TRUE(probe.ends_with(" 0 0 0 1")) << probe;
}

TEST(SequenceWriter, FieldTextIsMadeSafeAndEmptyFramesAreNotCounted) {
  const testing::TempDir dir;
  const auto path = dir / "text.igs.mha";
  SequenceWriter writer = create_ok(path);
  writer.begin_frame();
  writer.end_frame();  // no fields: takes no index
  writer.add_field("Implicit", "a frame opens by itself");
  writer.add_field("Bad=Name\n", "line one\r\nline two");
  writer.add_field("", "empty name");
  writer.begin_frame();  // ends the open frame first
  writer.add_number("Timestamp", 2);
  writer.end_frame();
  writer.end_frame();  // nothing open: no effect
  EXPECT_EQ(writer.frames(), 2u);
  ASSERT_TRUE(writer.flush().has_value());

  const SequenceFile file = read_sequence_ok(path);
  ASSERT_EQ(file.frames.size(), 2u);
  EXPECT_EQ(file.frames[0].index, 0u);
  EXPECT_EQ(file.frames[0].fields,
            (std::vector<std::pair<std::string, std::string>>{
                {"Implicit", "a frame opens by itself"}, {"Bad_Name_", "line one  line two"}, {"_", "empty name"}}));
  EXPECT_EQ(file.frames[1].index, 1u);
  EXPECT_EQ(file.frames[1].field("Timestamp"), "2");
}

TEST(SequenceWriter, BadExtraHeaderKeysAreRefusedByName) {
  const testing::TempDir dir;
  const auto path = dir / "bad.igs.mha";
  const std::vector<std::pair<std::string, std::string_view>> cases{{"Seq_Frame0000_Timestamp", "Seq_Frame"},
                                                                    {"DimSize", "sets itself"},
                                                                    {"ObjectType", "sets itself"},
                                                                    {"ElementType", "sets itself"},
                                                                    {"A=B", "'='"},
                                                                    {" Padded", "blanks"},
                                                                    {"", "is empty"},
                                                                    {"Two\nLines", "line break"}};
  for (const auto& [key, why] : cases) {
    auto writer = SequenceWriter::create(path, Header{{key, "1"}});
    ASSERT_FALSE(writer.has_value()) << key;
    EXPECT_EQ(writer.error().code, ErrorCode::InvalidArgument) << key;
    EXPECT_THAT(writer.error().message, HasSubstr(path.string())) << key;
    EXPECT_THAT(writer.error().message, HasSubstr(std::string(why))) << writer.error().message;
  }
  auto twice = SequenceWriter::create(path, Header{{"A", "1"}, {"B", "2"}, {"A", "3"}});
  ASSERT_FALSE(twice.has_value());
  EXPECT_THAT(twice.error().message, HasSubstr("'A' given twice"));
  EXPECT_FALSE(std::filesystem::exists(path)) << "nothing is created for a bad header";
}

TEST(SequenceWriter, UnwritablePathIsAnIoErrorNamingIt) {
  const testing::TempDir dir;
  for (const auto& path : {dir / "no_such_folder" / "x.igs.mha", dir.path()}) {
    auto writer = SequenceWriter::create(path, {});
    ASSERT_FALSE(writer.has_value()) << path;
    EXPECT_EQ(writer.error().code, ErrorCode::Io);
    EXPECT_THAT(writer.error().message, HasSubstr(path.string()));
  }
  if (std::filesystem::exists("/dev/full")) {
    auto full = SequenceWriter::create("/dev/full", {});
    ASSERT_FALSE(full.has_value());
    EXPECT_EQ(full.error().code, ErrorCode::Io);
    EXPECT_THAT(full.error().message, HasSubstr("/dev/full: cannot write the header"));
  }
}

/// Sets the file size limit of this process for its lifetime (writes beyond it fail with
/// EFBIG instead of raising SIGXFSZ).
class FileSizeLimit {
 public:
  explicit FileSizeLimit(rlim_t bytes) {
    ::getrlimit(RLIMIT_FSIZE, &saved_);
    old_handler_ = ::signal(SIGXFSZ, SIG_IGN);
    rlimit limit = saved_;
    limit.rlim_cur = bytes;
    ok_ = ::setrlimit(RLIMIT_FSIZE, &limit) == 0;
  }
  ~FileSizeLimit() {
    ::setrlimit(RLIMIT_FSIZE, &saved_);
    ::signal(SIGXFSZ, old_handler_);
  }
  FileSizeLimit(const FileSizeLimit&) = delete;
  FileSizeLimit& operator=(const FileSizeLimit&) = delete;
  [[nodiscard]] bool ok() const { return ok_; }

 private:
  rlimit saved_{};
  sighandler_t old_handler_ = SIG_DFL;
  bool ok_ = false;
};

TEST(SequenceWriter, FailedFlushKeepsTheFramesAndALaterFlushWritesThem) {
  const testing::TempDir dir;
  const auto path = dir / "retry.igs.mha";
  SequenceWriter writer = create_ok(path);
  for (std::size_t i = 0; i < 10; ++i) {
    writer.begin_frame();
    writer.add_number("Timestamp", static_cast<double>(i));
    writer.end_frame();
  }
  ASSERT_TRUE(writer.flush().has_value());
  const auto size = std::filesystem::file_size(path);
  for (std::size_t i = 10; i < 300; ++i) {
    writer.begin_frame();
    writer.add_number("Timestamp", static_cast<double>(i));
    writer.add_field("Padding", std::string(40, 'x'));
    writer.end_frame();
  }
  {
    const FileSizeLimit limit(size + 1000);  // room for some of the new frames, not all
    ASSERT_TRUE(limit.ok());
    auto failed = writer.flush();
    ASSERT_FALSE(failed.has_value());
    EXPECT_EQ(failed.error().code, ErrorCode::Io);
    EXPECT_THAT(failed.error().message, HasSubstr(path.string() + ": cannot write frames 10..299"));
    EXPECT_EQ(writer.flushed_frames(), 10u);
  }
  auto retried = writer.flush();
  ASSERT_TRUE(retried.has_value()) << retried.error().message;
  EXPECT_EQ(writer.flushed_frames(), 300u);
  const SequenceFile file = read_sequence_ok(path);
  ASSERT_EQ(file.frames.size(), 300u);
  for (std::size_t i = 0; i < 300; ++i) {
    EXPECT_EQ(file.frames[i].index, i);
    EXPECT_EQ(file.frames[i].field("Timestamp"), std::to_string(i));
  }
  EXPECT_EQ(file.header_value("DimSize"), "0 0 300");
}

TEST(SequenceWriter, WhileWritesFailTheBacklogIsBoundedAndTheDroppedFramesAreCountedOnce) {
  const testing::TempDir dir;
  const auto path = dir / "full.igs.mha";
  SequenceWriter writer = create_ok(path);
  writer.set_backlog_limit(2000);
  const auto add = [&](std::size_t i) {
    writer.begin_frame();
    writer.add_number("Timestamp", static_cast<double>(i));
    writer.add_field("Padding", std::string(60, 'x'));  // 113 bytes a frame (index below 10000)
    writer.end_frame();
  };
  // While writes succeed the limit does not apply: a flush may carry more (a run as fast as
  // possible ends more than 64 MiB of frames in 0.5 s).
  std::size_t next = 0;
  for (int k = 0; k < 30; ++k) add(next++);
  EXPECT_EQ(writer.lost_frames(), 0u);
  ASSERT_TRUE(writer.flush().has_value());
  EXPECT_EQ(writer.flushed_frames(), 30u);
  const auto size = std::filesystem::file_size(path);
  {
    const FileSizeLimit limit(size);  // the disk is full from here
    ASSERT_TRUE(limit.ok());
    for (int flush = 0; flush < 5; ++flush) {
      for (int k = 0; k < 10; ++k) add(next++);
      auto failed = writer.flush();
      ASSERT_FALSE(failed.has_value());
      EXPECT_EQ(failed.error().code, ErrorCode::Io);
    }
    // Frames are kept while at most 2000 bytes wait: 18 (the 18th brings 17 * 113 = 1921 to
    // 2034); the 32 ended after them were dropped.
    EXPECT_EQ(writer.flushed_frames(), 30u);
    EXPECT_EQ(writer.frames(), 48u);
    EXPECT_EQ(writer.lost_frames(), 32u);
  }
  // Space comes back: the kept frames are written, the drop is reported once, with its count.
  const std::size_t kept = writer.frames();
  auto reported = writer.flush();
  ASSERT_FALSE(reported.has_value());
  EXPECT_EQ(reported.error().code, ErrorCode::Io);
  EXPECT_THAT(reported.error().message,
              HasSubstr(fmt::format("{}: 32 frames were not kept while writes failed", path.string())));
  EXPECT_EQ(writer.flushed_frames(), kept);
  add(next++);
  ASSERT_TRUE(writer.flush().has_value());
  const SequenceFile file = read_sequence_ok(path);
  ASSERT_EQ(file.frames.size(), kept + 1);
  for (std::size_t i = 0; i < file.frames.size(); ++i) EXPECT_EQ(file.frames[i].index, i);  // no gap in the indices
  EXPECT_EQ(file.frames.back().field("Timestamp"), "80");  // frames 48..79 were dropped
  EXPECT_EQ(file.frames[kept - 1].field("Timestamp"), std::to_string(kept - 1));
}

TEST(SequenceWriter, CloseIsIdempotentAndTheDestructorFlushes) {
  const testing::TempDir dir;
  const auto path = dir / "close.igs.mha";
  {
    SequenceWriter writer = create_ok(path);
    writer.add_field("Timestamp", "1");
    writer.end_frame();
    writer.add_field("Timestamp", "2");  // left open: close ends it
    ASSERT_TRUE(writer.close().has_value());
    EXPECT_EQ(writer.frames(), 2u);
    EXPECT_TRUE(writer.close().has_value());
    auto after = writer.flush();
    ASSERT_FALSE(after.has_value());
    EXPECT_EQ(after.error().code, ErrorCode::Io);
    EXPECT_THAT(after.error().message, HasSubstr("closed"));
  }
  EXPECT_EQ(read_sequence_ok(path).frames.size(), 2u);

  const auto moved_path = dir / "moved.igs.mha";
  {
    SequenceWriter first = create_ok(moved_path);
    first.add_field("Timestamp", "1");
    first.end_frame();
    SequenceWriter second = std::move(first);
    second.add_field("Timestamp", "2");
    second.end_frame();
    EXPECT_EQ(second.frames(), 2u);
    // No flush, no close: the destructor of `second` writes both; `first` owns nothing.
  }
  const SequenceFile file = read_sequence_ok(moved_path);
  ASSERT_EQ(file.frames.size(), 2u);
  EXPECT_EQ(file.frames[1].field("Timestamp"), "2");
}

TEST(SequenceWriter, NoHeapAllocationPerFrameOnceWarm) {
  const testing::TempDir dir;
  SequenceWriter writer = create_ok(dir / "warm.igs.mha");
  const Pose pose = test_pose(3.0);
  const auto write_batch = [&] {
    for (int i = 0; i < 200; ++i) {
      writer.begin_frame();
      writer.add_number("Timestamp", 1234.5678 + i);
      writer.add_matrix("ToolToTrackerTransform", pose);
      writer.add_field("ToolToTrackerTransformStatus", "OK");
      writer.end_frame();
    }
    return writer.flush().has_value();
  };
  ASSERT_TRUE(write_batch());
  ASSERT_TRUE(write_batch());
  {
    const long before = ::hybridtrack::testing::allocations.load();
    int* volatile probe = new int(1);
    delete probe;
    ASSERT_GT(::hybridtrack::testing::allocations.load(), before) << "the allocation probe does not count";
  }
  const long before = ::hybridtrack::testing::allocations.load();
  const bool third = write_batch();
  const bool fourth = write_batch();
  EXPECT_EQ(::hybridtrack::testing::allocations.load(), before);
  EXPECT_TRUE(third && fourth);
}

// ---------------------------------------------------------------------------------------
// Cut files and a killed writer

/// Frame `i` of the files below: a timestamp, a pose, its status and the frame number.
void add_test_frame(SequenceWriter& writer, std::size_t i) {
  const double k = static_cast<double>(i);
  writer.begin_frame();
  writer.add_number("Timestamp", 0.01 * k);
  writer.add_matrix("ToolToTrackerTransform", test_pose(k));
  writer.add_field("ToolToTrackerTransformStatus", i % 7 == 0 ? "MISSING" : "OK");
  writer.add_field("FrameNumber", std::to_string(i));
  writer.end_frame();
}

/// Checks that `frame` is frame `i` of `add_test_frame`, complete (all four fields) when
/// `complete`, else with a prefix of its fields.
void expect_test_frame(const SequenceFrame& frame, std::size_t i, bool complete = true) {
  ASSERT_EQ(frame.index, i);
  const std::vector<std::string_view> names{"Timestamp", "ToolToTrackerTransform", "ToolToTrackerTransformStatus",
                                            "FrameNumber"};
  if (complete) {
    ASSERT_EQ(frame.fields.size(), 4u) << "frame " << i;
  } else {
    ASSERT_LE(frame.fields.size(), 4u) << "frame " << i;
  }
  for (std::size_t f = 0; f < frame.fields.size(); ++f) ASSERT_EQ(frame.fields[f].first, names[f]) << "frame " << i;
  const double k = static_cast<double>(i);
  if (!frame.fields.empty()) {
    EXPECT_EQ(read_back(frame.fields[0].second), 0.01 * k) << "frame " << i;
  }
  if (frame.fields.size() > 1) {
    auto M = Eigen::Matrix4d(test_pose(k).matrix());
    std::string expected;
    for (int e = 0; e < 16; ++e) expected += (e == 0 ? "" : " ") + fmt::format("{}", M(e / 4, e % 4));
    EXPECT_EQ(frame.fields[1].second, expected) << "frame " << i;
  }
  if (frame.fields.size() > 2) {
    EXPECT_EQ(frame.fields[2].second, i % 7 == 0 ? "MISSING" : "OK") << "frame " << i;
  }
  if (frame.fields.size() > 3) {
    EXPECT_EQ(frame.fields[3].second, std::to_string(i)) << "frame " << i;
  }
}

TEST(SequenceWriterCut, FileCutAtAnyByteRecoversEveryFrameBeforeTheCut) {
  const testing::TempDir dir;
  const auto path = dir / "cut.igs.mha";
  {
    SequenceWriter writer = create_ok(path);
    for (std::size_t i = 0; i < 6; ++i) add_test_frame(writer, i);
    ASSERT_TRUE(writer.close().has_value());
  }
  auto text = read_text_file(path);
  ASSERT_TRUE(text.has_value());
  const std::size_t frames_start = text->find("Seq_Frame");
  ASSERT_NE(frames_start, std::string::npos);
  std::size_t strict_failures = 0;
  for (std::size_t cut = frames_start; cut <= text->size(); ++cut) {
    SCOPED_TRACE("cut at byte " + std::to_string(cut));
    const std::string_view part = std::string_view(*text).substr(0, cut);
    auto recovered = parse_sequence_recovering(part, "cut.igs.mha");
    ASSERT_TRUE(recovered.has_value()) << recovered.error().message;
    const auto& frames = recovered->file.frames;
    // Every complete line before the cut is kept: frames before the last are complete.
    for (std::size_t f = 0; f < frames.size(); ++f) {
      expect_test_frame(frames[f], f, f + 1 < frames.size() || recovered->complete);
    }
    const bool at_line_end = cut == 0 || (*text)[cut - 1] == '\n';
    EXPECT_EQ(recovered->dropped_line != 0, !at_line_end && !recovered->complete);
    if (recovered->dropped_line != 0) {
      EXPECT_THAT(recovered->dropped_reason, HasSubstr("without a line break"));
    }
    if (!parse_sequence(part, "cut.igs.mha")) ++strict_failures;
  }
  EXPECT_GT(strict_failures, 0u) << "parse_sequence stays strict about cut text";
}

TEST(SequenceWriterCut, FlushStoppedAnywhereLeavesTheOldOrTheNewFrames) {
  const testing::TempDir dir;
  const auto path = dir / "short.igs.mha";
  SequenceWriter writer = create_ok(path);
  for (std::size_t i = 0; i < 3; ++i) add_test_frame(writer, i);
  ASSERT_TRUE(writer.flush().has_value());
  auto before = read_text_file(path);
  for (std::size_t i = 3; i < 5; ++i) add_test_frame(writer, i);
  ASSERT_TRUE(writer.flush().has_value());
  auto after = read_text_file(path);
  ASSERT_TRUE(before && after);
  const std::string_view trailer = "ElementDataFile = LOCAL\n";
  ASSERT_TRUE(before->ends_with(trailer));
  const std::size_t data_end = before->size() - trailer.size();
  const std::size_t n_at = before->find("DimSize = 0 0 ") + 14;
  ASSERT_EQ((*before)[n_at], '3');
  ASSERT_EQ(after->substr(0, data_end), std::string(*before).replace(n_at, 1, "5").substr(0, data_end))
      << "only N in the DimSize line changes before the old trailer";

  // The first write (everything after the first 24 new bytes, behind the old trailer)
  // stopped after any number of bytes: readers still see exactly the old frames.
  for (std::size_t length = 0; data_end + trailer.size() + length <= after->size(); ++length) {
    SCOPED_TRACE("first write stopped after " + std::to_string(length) + " bytes");
    const std::string partial = *before + after->substr(data_end + trailer.size(), length);
    auto file = parse_sequence(partial, "short.igs.mha");
    ASSERT_TRUE(file.has_value()) << file.error().message;
    ASSERT_EQ(file->frames.size(), 3u);
    for (std::size_t f = 0; f < 3; ++f) expect_test_frame(file->frames[f], f);
  }
  // Both writes done, N not yet updated: the new frames.
  auto file = parse_sequence(std::string(*after).replace(n_at, 1, "3"), "short.igs.mha");
  ASSERT_TRUE(file.has_value()) << file.error().message;
  ASSERT_EQ(file->frames.size(), 5u);
  for (std::size_t f = 0; f < 5; ++f) expect_test_frame(file->frames[f], f);
}

/// Runs a child that writes frames for ever, flushing every 100 and reporting each flush on
/// a pipe; kills it with SIGKILL `delay_us` after it reported `min_frames`. Returns the last
/// flushed count it reported.
std::uint64_t run_and_kill_writer(const std::filesystem::path& path, std::uint64_t min_frames, unsigned delay_us) {
  int fds[2];
  EXPECT_EQ(::pipe(fds), 0);
  const pid_t child = ::fork();
  EXPECT_GE(child, 0);
  if (child == 0) {
    ::close(fds[0]);
    auto writer = SequenceWriter::create(path, {});
    if (!writer) ::_exit(2);
    for (std::size_t i = 0;; ++i) {
      add_test_frame(*writer, i);
      if ((i + 1) % 100 == 0) {
        if (!writer->flush()) ::_exit(3);
        const std::uint64_t flushed = writer->flushed_frames();
        if (::write(fds[1], &flushed, sizeof flushed) != static_cast<ssize_t>(sizeof flushed)) ::_exit(4);
      }
    }
  }
  ::close(fds[1]);
  std::uint64_t last = 0;
  const auto read_count = [&] {
    std::uint64_t count = 0;
    std::size_t got = 0;
    while (got < sizeof count) {
      const ssize_t n = ::read(fds[0], reinterpret_cast<char*>(&count) + got, sizeof count - got);
      if (n <= 0) return false;
      got += static_cast<std::size_t>(n);
    }
    last = count;
    return true;
  };
  bool reading = true;
  while (reading && last < min_frames) reading = read_count();
  ::usleep(delay_us);  // kill at any moment: while formatting, in a flush, in a pipe write
  ::kill(child, SIGKILL);
  int status = 0;
  EXPECT_EQ(::waitpid(child, &status, 0), child);
  while (read_count()) {
  }  // the counts the child reported before it died
  ::close(fds[0]);
  EXPECT_TRUE(WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL)
      << "the child ended by itself, exit code " << (WIFEXITED(status) ? WEXITSTATUS(status) : -1);
  return last;
}

TEST(SequenceWriterKill, KilledWriterKeepsEveryFlushedFrame) {
  // Several kills at random moments: with one write per flush about 7% of them left a line
  // cut in two (see sequence_writer.hpp).
  std::mt19937 rng(20240611);
  for (int round = 0; round < 8; ++round) {
    const unsigned delay_us = std::uniform_int_distribution<unsigned>(0, 3000)(rng);
    SCOPED_TRACE("round " + std::to_string(round) + ", kill " + std::to_string(delay_us) + " us after 3000 frames");
    const testing::TempDir dir;
    const auto path = dir / "killed.igs.mha";
    const std::uint64_t last = run_and_kill_writer(path, 3000, delay_us);
    ASSERT_GE(last, 3000u);

    auto file = read_sequence_file(path);
    ASSERT_TRUE(file.has_value()) << file.error().message;
    ASSERT_GE(file->frames.size(), last);
    for (std::size_t i = 0; i < file->frames.size(); ++i) expect_test_frame(file->frames[i], i);
    auto tool = extract_transform(*file, "ToolToTracker");
    ASSERT_TRUE(tool.has_value()) << tool.error().message;
    EXPECT_EQ(tool->size(), file->frames.size());
  }
}

}  // namespace
}  // namespace hybridtrack::io
