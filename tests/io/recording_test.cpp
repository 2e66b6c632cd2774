#include "hybridtrack/io/recording.hpp"

#include <fmt/format.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstdint>
#include <fstream>
#include <iostream>
#include <limits>
#include <string>
#include <string_view>
#include <vector>

#include "hybridtrack/core/numbers.hpp"
#include "hybridtrack/io/plus_sequence.hpp"
#include "hybridtrack/io/text_file.hpp"
#include "io/temp_dir.hpp"
#include "support/allocation_probe.hpp"

namespace hybridtrack::io {
namespace {

using ::testing::HasSubstr;

/// Equal as doubles, or both NaN, with the same sign (0 and -0 differ).
bool same_number(double a, double b) {
  if (std::isnan(a) || std::isnan(b)) return std::isnan(a) && std::isnan(b);
  return a == b && std::signbit(a) == std::signbit(b);
}

void expect_same_pose(const Pose& a, const Pose& b, const std::string& what) {
  EXPECT_LT((a.translation() - b.translation()).cwiseAbs().maxCoeff(), 1e-12) << what;
  EXPECT_LT(rotation_distance_rad(a, b), 1e-12) << what;
}

void expect_same_sample(const Sample& a, const Sample& b, const std::string& what) {
  EXPECT_EQ(a.device_id, b.device_id) << what;
  EXPECT_EQ(a.sensor_id, b.sensor_id) << what;
  EXPECT_EQ(a.source, b.source) << what;
  EXPECT_EQ(a.status, b.status) << what;
  expect_same_pose(a.pose, b.pose, what);
  EXPECT_TRUE(same_number(a.time.device_s, b.time.device_s)) << what << ": " << a.time.device_s;
  EXPECT_TRUE(same_number(a.time.host_s, b.time.host_s)) << what << ": " << a.time.host_s;
  EXPECT_TRUE(same_number(a.error_mm, b.error_mm)) << what << ": " << a.error_mm << " vs " << b.error_mm;
  EXPECT_TRUE(same_number(a.device_quality, b.device_quality)) << what << ": " << a.device_quality;
}

void expect_same_tool_pose(const ToolPose& a, const ToolPose& b, const std::string& what) {
  EXPECT_EQ(a.tool, b.tool) << what;
  EXPECT_TRUE(same_number(a.t_s, b.t_s)) << what << ": " << a.t_s << " vs " << b.t_s;
  expect_same_pose(a.T_ref_tool, b.T_ref_tool, what);
  EXPECT_EQ(a.source, b.source) << what;
  EXPECT_EQ(a.status, b.status) << what;
  EXPECT_TRUE(same_number(a.error_bound_mm, b.error_bound_mm)) << what << ": " << a.error_bound_mm;
  EXPECT_TRUE(same_number(a.age_s, b.age_s)) << what << ": " << a.age_s;
  EXPECT_EQ(a.flags, b.flags) << what;
}

void expect_same_events(const std::vector<RecordedEvent>& got, const std::vector<RecordedEvent>& want) {
  ASSERT_EQ(got.size(), want.size());
  for (std::size_t e = 0; e < got.size(); ++e) {
    const std::string what = "event " + std::to_string(e);
    ASSERT_EQ(got[e].kind, want[e].kind) << what;
    EXPECT_EQ(got[e].frame_index, want[e].frame_index) << what;
    EXPECT_TRUE(same_number(got[e].t_s, want[e].t_s)) << what;
    ASSERT_EQ(got[e].samples.size(), want[e].samples.size()) << what;
    for (std::size_t k = 0; k < got[e].samples.size(); ++k) {
      expect_same_sample(got[e].samples[k], want[e].samples[k], what + ", sample " + std::to_string(k));
    }
    ASSERT_EQ(got[e].poses.size(), want[e].poses.size()) << what;
    for (std::size_t k = 0; k < got[e].poses.size(); ++k) {
      expect_same_tool_pose(got[e].poses[k], want[e].poses[k], what + ", pose " + std::to_string(k));
    }
  }
}

Pose some_pose(double k) {
  auto pose = Pose::from_rotation_vector(Eigen::Vector3d(0.3 * std::sin(k), -0.7, 0.1 * k),
                                         Eigen::Vector3d(100.0 / 3.0 + k, -2e-5 * k, 1e4 / 7.0));
  EXPECT_TRUE(pose.has_value());
  return pose ? *pose : Pose{};
}

/// Stylus: LEDs and three EM sensors; Probe: LEDs only; Needle: one EM sensor, no LEDs.
RecordingInfo test_info() {
  RecordingInfo info;
  info.scenario = "paper-lab";
  info.seed = 18446744073709551615ull;
  info.mode = "fused";
  info.calibration = "calibrations/lab = 2 (copy).json";
  info.reference = "Tracker";
  info.optical_device = 0;
  info.em_device = 1;
  info.tools = {{"Stylus", 0, {3, 4, 5}}, {"Probe", 1, {}}, {"Needle", std::nullopt, {7}}};
  info.utc_start_s = 1718000000.125;
  return info;
}

Sample sample(std::uint32_t device, std::uint32_t sensor, Source source, double host_s, double device_s, double k) {
  Sample s;
  s.device_id = device;
  s.sensor_id = sensor;
  s.source = source;
  s.status = TrackingStatus::Ok;
  s.pose = some_pose(k);
  s.time = {device_s, host_s};
  s.error_mm = 0.1 + 0.01 * k;
  s.device_quality = source == Source::Em ? 0.02 * k : kNaN;
  return s;
}

ToolPose tool_pose(std::uint32_t tool, double t_s, TrackingStatus status, double k) {
  ToolPose p;
  p.tool = tool;
  p.t_s = t_s;
  p.T_ref_tool = some_pose(k);
  p.source = Source::Fused;
  p.status = status;
  p.error_bound_mm = 0.35 + k;
  p.age_s = 0.004;
  p.flags = kFlagEmDistorted | kFlagHandOver;
  return p;
}

/// Events of a short session: what the writer is given, and the events expected back.
struct Session {
  std::vector<RecordedEvent> events;
  void samples(std::size_t frame, std::vector<Sample> s) {
    events.push_back({RecordedEvent::Kind::Samples, frame, s.front().time.host_s, std::move(s), {}});
  }
  void poses(std::size_t frame, std::vector<ToolPose> p) {
    events.push_back({RecordedEvent::Kind::Poses, frame, p.front().t_s, {}, std::move(p)});
  }
};

Session test_session() {
  Session s;
  std::size_t frame = 0;
  for (int cycle = 0; cycle < 4; ++cycle) {
    const double t = 10.0 + 0.05 * cycle;
    const double k = 10.0 * cycle;
    // Optical: two tools and an unknown handle (invalid, error unknown, no quality).
    Sample unknown = sample(0, 9, Source::Optical, t, 5.0 + 0.05 * cycle, k + 3);
    unknown.status = TrackingStatus::Invalid;
    unknown.error_mm = kInf;
    s.samples(frame++, {sample(0, 0, Source::Optical, t, 5.0 + 0.05 * cycle, k + 1),
                        sample(0, 1, Source::Optical, t, 5.0 + 0.05 * cycle, k + 2), unknown});
    // EM at the same host time: another device, so another frame. Three sensors of the
    // stylus, the needle's, and one that belongs to no tool.
    Sample distorted = sample(1, 7, Source::Em, t, 1e9 + cycle, k + 7);
    distorted.status = TrackingStatus::Distorted;
    s.samples(
        frame++,
        {sample(1, 3, Source::Em, t, 1e9 + cycle, k + 4), sample(1, 4, Source::Em, t, 1e9 + cycle, k + 5),
         sample(1, 5, Source::Em, t, 1e9 + cycle, k + 6), distorted, sample(1, 12, Source::Em, t, 1e9 + cycle, k + 8)});
    // The same sensor again at the same time: a new frame.
    s.samples(frame++, {sample(1, 3, Source::Em, t, 1e9 + cycle, k + 9)});
    // A pose set: the needle missing (no bound, no age), the probe stale and served for a
    // later time than the others.
    ToolPose missing = tool_pose(2, t, TrackingStatus::Missing, k + 11);
    missing.error_bound_mm = kInf;
    missing.age_s = kInf;
    missing.flags = kFlagOccluded;
    missing.source = Source::None;
    ToolPose stale = tool_pose(1, t + 0.001, TrackingStatus::Stale, k + 12);
    stale.source = Source::Optical;
    s.poses(frame++, {tool_pose(0, t, TrackingStatus::Ok, k + 10), stale, missing});
  }
  return s;
}

RecordingWriter create_ok(const std::filesystem::path& path, const RecordingInfo& info) {
  auto writer = RecordingWriter::create(path, info);
  EXPECT_TRUE(writer.has_value()) << (writer ? "" : writer.error().message);
  if (!writer) std::abort();
  return std::move(*writer);
}

/// Writes `session`, flushing after every `flush_every` events.
void write_session(RecordingWriter& writer, const Session& session, std::size_t flush_every = 3) {
  for (std::size_t e = 0; e < session.events.size(); ++e) {
    const RecordedEvent& event = session.events[e];
    for (const Sample& s : event.samples) writer.add_sample(s);
    if (event.kind == RecordedEvent::Kind::Poses) writer.add_pose_set(event.poses);
    if ((e + 1) % flush_every == 0) {
      ASSERT_TRUE(writer.flush().has_value());
    }
  }
}

Recording read_recording_ok(const std::filesystem::path& path) {
  auto recording = read_recording(path);
  EXPECT_TRUE(recording.has_value()) << (recording ? "" : recording.error().message);
  return recording ? *recording : Recording{};
}

void write_bytes(const std::filesystem::path& path, std::string_view bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

// ---------------------------------------------------------------------------------------
// Names

TEST(RecordingNames, SampleAndPoseFieldNames) {
  const RecordingInfo info = test_info();
  EXPECT_EQ(sample_field_name(info, 0, 0), "StylusToOptical");
  EXPECT_EQ(sample_field_name(info, 0, 1), "ProbeToOptical");
  EXPECT_EQ(sample_field_name(info, 0, 9), "Device0Sensor9");
  EXPECT_EQ(sample_field_name(info, 1, 3), "StylusSensor0ToEm");
  EXPECT_EQ(sample_field_name(info, 1, 5), "StylusSensor2ToEm");
  EXPECT_EQ(sample_field_name(info, 1, 7), "NeedleSensor0ToEm");
  EXPECT_EQ(sample_field_name(info, 1, 0), "Device1Sensor0");  // handle 0 is optical, not EM
  EXPECT_EQ(sample_field_name(info, 4, 3), "Device4Sensor3");
  EXPECT_EQ(pose_field_name(info, 0), "StylusToTracker");
  EXPECT_EQ(pose_field_name(info, 2), "NeedleToTracker");
  // Relative to a reference tool: the others are in its frame, the reference itself stays in
  // the tracker's.
  RecordingInfo relative = info;
  relative.reference = "Probe";
  EXPECT_EQ(pose_field_name(relative, 0), "StylusToProbe");
  EXPECT_EQ(pose_field_name(relative, 1), "ProbeToTracker");
}

// ---------------------------------------------------------------------------------------
// Writing and reading back

TEST(RecordingRoundTrip, EverySampleAndPoseSetReadsBackExactly) {
  const testing::TempDir dir;
  const auto path = dir / "session.igs.mha";
  const RecordingInfo info = test_info();
  const Session session = test_session();
  {
    RecordingWriter writer = create_ok(path, info);
    write_session(writer, session);
    EXPECT_EQ(writer.frames(), session.events.size());
    EXPECT_EQ(writer.dropped_poses(), 0u);
    ASSERT_TRUE(writer.close().has_value());
  }
  const Recording recording = read_recording_ok(path);
  EXPECT_EQ(recording.info, info);
  EXPECT_FALSE(recording.imported);
  EXPECT_FALSE(recording.truncated);
  EXPECT_EQ(recording.skipped_frames, 0u);
  expect_same_events(recording.events, session.events);
  EXPECT_EQ(recording.sample_count(), 4u * (3 + 5 + 1));
  EXPECT_EQ(recording.pose_set_count(), 4u);

  // The same through an already parsed file, and the names PLUS and Slicer see.
  auto file = read_sequence_file(path);
  ASSERT_TRUE(file.has_value()) << file.error().message;
  auto again = recording_from_sequence(*file);
  ASSERT_TRUE(again.has_value()) << again.error().message;
  expect_same_events(again->events, session.events);
  EXPECT_EQ(file->header_value("HybridtrackRecording"), "1");
  EXPECT_EQ(file->header_value("HybridtrackTools"), "Stylus:0:3,4,5;Probe:1:;Needle:-:7");
  EXPECT_EQ(file->header_value("HybridtrackSeed"), "18446744073709551615");
  EXPECT_EQ(file->header_value("DimSize"), "0 0 16");
  const auto names = file->transform_names();
  for (const char* name :
       {"StylusToOptical", "ProbeToOptical", "Device0Sensor9", "StylusSensor0ToEm", "StylusSensor2ToEm",
        "NeedleSensor0ToEm", "Device1Sensor12", "StylusToTracker", "ProbeToTracker", "NeedleToTracker"}) {
    EXPECT_NE(std::find(names.begin(), names.end(), name), names.end()) << name;
  }
  const SequenceFrame& first = file->frames.front();
  EXPECT_EQ(first.fields.front().first, "Timestamp");
  EXPECT_EQ(first.field("FrameNumber"), "0");
  EXPECT_EQ(first.field("Source"), "optical");
  EXPECT_EQ(first.field("Device0Sensor9TransformStatus"), "INVALID");
  EXPECT_EQ(first.field("Device0Sensor9Error"), "inf");
  EXPECT_EQ(first.field("StylusToOpticalQuality"), "nan");
  EXPECT_EQ(first.fields.back(), (std::pair<std::string, std::string>{"HybridtrackEvent", "samples"}));
  const SequenceFrame& poses = file->frames[3];
  EXPECT_EQ(poses.field("NeedleToTrackerTransformStatus"), "MISSING");
  EXPECT_EQ(poses.field("ProbeToTrackerTransformStatus"), "STALE");
  EXPECT_EQ(poses.field("NeedleToTrackerErrorBound"), "inf");
  EXPECT_EQ(poses.field("StylusToTrackerFlags"), "18");
  EXPECT_EQ(poses.field("StylusToTrackerSource"), "fused");
  EXPECT_TRUE(poses.field("ProbeToTrackerTime").has_value());  // only the pose served for another time
  EXPECT_FALSE(poses.field("StylusToTrackerTime").has_value());
  EXPECT_EQ(poses.fields.back(), (std::pair<std::string, std::string>{"HybridtrackEvent", "poses"}));
}

TEST(RecordingRoundTrip, InfoWithoutToolsEmptyTextAndNoUtc) {
  const testing::TempDir dir;
  const auto path = dir / "bare.igs.mha";
  RecordingInfo info;  // empty texts, NaN UTC, default devices
  info.reference = "Reference";
  info.tools = {{"Plate", std::nullopt, {}}};  // neither LEDs nor EM sensors
  {
    RecordingWriter writer = create_ok(path, info);
    Sample s = sample(0, 0, Source::Optical, -0.0, 0.0, 1.0);  // handle 0 belongs to no tool
    writer.add_sample(s);
    ASSERT_TRUE(writer.close().has_value());
  }
  const Recording recording = read_recording_ok(path);
  EXPECT_TRUE(std::isnan(recording.info.utc_start_s));
  RecordingInfo back = recording.info;
  back.utc_start_s = 0;
  info.utc_start_s = 0;
  EXPECT_EQ(back, info);
  ASSERT_EQ(recording.events.size(), 1u);
  ASSERT_EQ(recording.events[0].samples.size(), 1u);
  EXPECT_EQ(recording.events[0].samples[0].sensor_id, 0u);
  EXPECT_TRUE(std::signbit(recording.events[0].t_s));  // -0 stays -0

  auto file = read_sequence_file(path);
  ASSERT_TRUE(file.has_value());
  EXPECT_EQ(file->header_value("HybridtrackTools"), "Plate:-:");
  EXPECT_EQ(file->header_value("HybridtrackScenario"), "");
  EXPECT_EQ(file->header_value("HybridtrackUtcStart"), "nan");
  EXPECT_TRUE(file->frames[0].field("Device0Sensor0Transform").has_value());
}

TEST(RecordingRoundTrip, BadPosesAreDroppedAndCounted) {
  const testing::TempDir dir;
  const auto path = dir / "drops.igs.mha";
  RecordingWriter writer = create_ok(path, test_info());
  const std::array<ToolPose, 4> poses{
      tool_pose(0, 1.0, TrackingStatus::Ok, 1), tool_pose(7, 1.0, TrackingStatus::Ok, 2),
      tool_pose(0, 1.0, TrackingStatus::Ok, 3), tool_pose(2, 1.0, TrackingStatus::Uncertain, 4)};
  writer.add_pose_set(poses);
  writer.add_pose_set({});  // nothing to write
  EXPECT_EQ(writer.dropped_poses(), 2u);
  EXPECT_EQ(writer.frames(), 1u);
  ASSERT_TRUE(writer.close().has_value());
  const Recording recording = read_recording_ok(path);
  ASSERT_EQ(recording.events.size(), 1u);
  ASSERT_EQ(recording.events[0].poses.size(), 2u);
  expect_same_tool_pose(recording.events[0].poses[0], poses[0], "first");
  expect_same_tool_pose(recording.events[0].poses[1], poses[3], "uncertain");
}

TEST(RecordingCreate, RefusesInfoThatWouldNotReadBack) {
  const testing::TempDir dir;
  const auto path = dir / "refused.igs.mha";
  struct Case {
    RecordingInfo info;
    std::string_view expected;
  };
  std::vector<Case> cases;
  const auto with = [&](auto change, std::string_view expected) {
    RecordingInfo info = test_info();
    change(info);
    cases.push_back({info, expected});
  };
  with([](RecordingInfo& i) { i.tools[1].name = "Pro be"; }, "'Pro be' is not letters and digits");
  with([](RecordingInfo& i) { i.tools[1].name = ""; }, "tool 1: name ''");
  with([](RecordingInfo& i) { i.tools[2].name = "Stylus"; }, "tool name 'Stylus' is repeated");
  with([](RecordingInfo& i) { i.tools[1].optical_id = 0; }, "optical handle 0 belongs to two tools");
  with([](RecordingInfo& i) { i.tools[2].em_ids = {4}; }, "EM sensor 4 is listed twice");
  with([](RecordingInfo& i) { i.tools[0].em_ids = {3, 3}; }, "EM sensor 3 is listed twice");
  with([](RecordingInfo& i) { i.reference = "Optical Tracker"; }, "reference 'Optical Tracker'");
  with([](RecordingInfo& i) { i.scenario = "two\nlines"; }, "scenario 'two\\x0alines' contains a line break");
  with([](RecordingInfo& i) { i.calibration = "cal.json "; }, "calibration 'cal.json ' has blanks at its ends");
  for (const Case& c : cases) {
    auto writer = RecordingWriter::create(path, c.info);
    ASSERT_FALSE(writer.has_value()) << c.expected;
    EXPECT_EQ(writer.error().code, ErrorCode::InvalidArgument);
    EXPECT_THAT(writer.error().message, HasSubstr(path.string()));
    EXPECT_THAT(writer.error().message, HasSubstr(std::string(c.expected)));
  }
  EXPECT_FALSE(std::filesystem::exists(path));
  auto io = RecordingWriter::create(dir / "missing" / "x.igs.mha", test_info());
  ASSERT_FALSE(io.has_value());
  EXPECT_EQ(io.error().code, ErrorCode::Io);
  EXPECT_THAT(io.error().message, HasSubstr("x.igs.mha"));
}

TEST(RecordingRoundTrip, DestructorEndsTheOpenFrameAndMovesKeepOwnership) {
  const testing::TempDir dir;
  const auto path = dir / "moved.igs.mha";
  const Session session = test_session();
  {
    RecordingWriter first = create_ok(path, test_info());
    first.add_sample(session.events[0].samples[0]);
    RecordingWriter second = std::move(first);
    second.add_sample(session.events[0].samples[1]);  // joins the open frame
    EXPECT_EQ(second.frames(), 1u);
  }
  const Recording recording = read_recording_ok(path);
  ASSERT_EQ(recording.events.size(), 1u);
  EXPECT_EQ(recording.events[0].samples.size(), 2u);
}

TEST(RecordingRoundTrip, NoHeapAllocationPerSampleOrPoseSetOnceWarm) {
  const testing::TempDir dir;
  RecordingWriter writer = create_ok(dir / "warm.igs.mha", test_info());
  const Session session = test_session();
  const auto write_all = [&] {
    for (const RecordedEvent& event : session.events) {
      for (const Sample& s : event.samples) writer.add_sample(s);
      if (event.kind == RecordedEvent::Kind::Poses) writer.add_pose_set(event.poses);
    }
    return writer.flush().has_value();
  };
  ASSERT_TRUE(write_all());
  ASSERT_TRUE(write_all());
  const long before = ::hybridtrack::testing::allocations.load();
  const bool third = write_all();
  const bool fourth = write_all();
  EXPECT_EQ(::hybridtrack::testing::allocations.load(), before);
  EXPECT_TRUE(third && fourth);
}

TEST(RecordingRoundTrip, BytesPerFrame) {
  // A 2-tool pose set and a 3-sensor EM sample frame, with typical numbers: for sizing disks.
  const testing::TempDir dir;
  const auto path = dir / "size.igs.mha";
  RecordingInfo info = test_info();
  info.tools = {{"Stylus", 0, {0, 1, 2}}, {"Probe", 1, {}}};
  RecordingWriter writer = create_ok(path, info);
  ASSERT_TRUE(writer.flush().has_value());
  auto size_after = [&] {
    EXPECT_TRUE(writer.flush().has_value());
    return std::filesystem::file_size(path);
  };
  const auto empty = size_after();
  const int n = 100;
  for (int i = 0; i < n; ++i) {
    const double t = 1234.5678901 + 0.016667 * i;
    for (std::uint32_t s = 0; s < 3; ++s) {
      Sample em = sample(1, s, Source::Em, t, 98765.4321 + 0.025 * i, i + 0.37 * s);
      em.error_mm = 0.8123456789;
      em.device_quality = 0.0123;
      writer.add_sample(em);
    }
  }
  const auto em_frames = size_after();
  for (int i = 0; i < n; ++i) {
    const double t = 1234.5678901 + 0.016667 * i;
    const std::array<ToolPose, 2> poses{tool_pose(0, t, TrackingStatus::Ok, i),
                                        tool_pose(1, t, TrackingStatus::Ok, i + 0.5)};
    writer.add_pose_set(poses);
  }
  const auto pose_frames = size_after();
  for (int i = 0; i < n; ++i) {
    const double t = 1234.5678901 + 0.016667 * i;
    for (std::uint32_t s = 0; s < 2; ++s) {
      Sample optical = sample(0, s, Source::Optical, t, 3456.789012 + 0.016667 * i, i + 0.37 * s);
      optical.error_mm = 0.25123456789;
      writer.add_sample(optical);
    }
  }
  const auto optical_frames = size_after();
  const double em_bytes = static_cast<double>(em_frames - empty) / n;
  const double pose_bytes = static_cast<double>(pose_frames - em_frames) / n;
  const double optical_bytes = static_cast<double>(optical_frames - pose_frames) / n;
  std::cout << "[ bytes    ] 3-sensor EM sample frame: " << em_bytes << " B, 2-tool pose set: " << pose_bytes
            << " B, 2-tool optical sample frame: " << optical_bytes << " B\n";
  ::testing::Test::RecordProperty("em_frame_bytes", std::to_string(em_bytes));
  ::testing::Test::RecordProperty("pose_frame_bytes", std::to_string(pose_bytes));
  // Exact numbers cost: about 0.5 kB per sample or pose. More would be a regression.
  EXPECT_GT(em_bytes, 1000.0);
  EXPECT_LT(em_bytes, 2000.0);
  EXPECT_GT(pose_bytes, 700.0);
  EXPECT_LT(pose_bytes, 1500.0);
}

// ---------------------------------------------------------------------------------------
// Files cut short, corrupt or from a later version

TEST(RecordingCut, FileCutAnywhereReadsUpToItsLastCompleteFrame) {
  const testing::TempDir dir;
  const auto path = dir / "full.igs.mha";
  Session session = test_session();
  session.events.resize(5);  // every kind of frame, and one more
  {
    RecordingWriter writer = create_ok(path, test_info());
    write_session(writer, session);
    ASSERT_TRUE(writer.close().has_value());
  }
  auto text = read_text_file(path);
  ASSERT_TRUE(text.has_value());
  const std::size_t frames_start = text->find("Seq_Frame");
  const std::size_t trailer = text->find("ElementDataFile");
  ASSERT_NE(frames_start, std::string::npos);
  const auto cut_path = dir / "cut.igs.mha";
  std::size_t checked = 0;
  // At every byte; the file itself (read_recording) every 25th cut, the parsed text
  // (parse_sequence_recovering) for the others.
  for (std::size_t cut = frames_start; cut < trailer; ++cut, ++checked) {
    SCOPED_TRACE("cut at byte " + std::to_string(cut));
    const std::string_view part = std::string_view(*text).substr(0, cut);
    // Complete frames: those whose last line (HybridtrackEvent) ends before the cut.
    std::size_t complete = 0;
    for (std::size_t at = part.find("_HybridtrackEvent = "); at != std::string_view::npos;
         at = part.find("_HybridtrackEvent = ", at + 1)) {
      if (part.find('\n', at) != std::string_view::npos) ++complete;
    }
    Recording recording;
    const bool from_file = checked % 25 == 0;
    if (from_file) {
      write_bytes(cut_path, part);
      recording = read_recording_ok(cut_path);
      EXPECT_THAT(recording.truncation, HasSubstr("cut.igs.mha: cut short"));
      if (part.back() != '\n') {
        EXPECT_THAT(recording.truncation, HasSubstr("dropped line"));
      }
    } else {
      auto recovered = parse_sequence_recovering(part, "cut.igs.mha");
      ASSERT_TRUE(recovered.has_value()) << recovered.error().message;
      auto decoded = recording_from_sequence(recovered->file);
      ASSERT_TRUE(decoded.has_value()) << decoded.error().message;
      recording = std::move(*decoded);
    }
    EXPECT_TRUE(recording.truncated);
    EXPECT_EQ(recording.skipped_frames, 0u);
    ASSERT_EQ(recording.events.size(), complete);
    // The kept frames are exact (the earlier ones in full now and then: they do not change).
    const auto first = from_file || complete == 0 ? 0 : complete - 1;
    expect_same_events(std::vector<RecordedEvent>(recording.events.begin() + static_cast<std::ptrdiff_t>(first),
                                                  recording.events.end()),
                       std::vector<RecordedEvent>(session.events.begin() + static_cast<std::ptrdiff_t>(first),
                                                  session.events.begin() + static_cast<std::ptrdiff_t>(complete)));
  }
  EXPECT_GT(checked, 5000u);

  // Cut exactly after a frame: nothing dropped, still reported as cut short.
  const std::size_t after_frame = text->find("HybridtrackEvent = poses\n") + 25;
  write_bytes(cut_path, text->substr(0, after_frame));
  const Recording clean_cut = read_recording_ok(cut_path);
  EXPECT_TRUE(clean_cut.truncated);
  EXPECT_THAT(clean_cut.truncation, ::testing::Not(HasSubstr("dropped")));
  EXPECT_EQ(clean_cut.events.size(), 4u);  // frames 0-3
  // A strict reader refuses a line cut in two; read_recording recovers.
  write_bytes(cut_path, text->substr(0, after_frame + 40));  // into frame 4's second line
  EXPECT_FALSE(read_sequence_file(cut_path).has_value());
  const Recording line_cut = read_recording_ok(cut_path);
  EXPECT_EQ(line_cut.events.size(), 4u);
  EXPECT_THAT(line_cut.truncation, HasSubstr("dropped line"));
  EXPECT_THAT(line_cut.truncation, HasSubstr("dropped frame 4: incomplete"));
}

TEST(RecordingCut, HeaderCutShortIsAnError) {
  const testing::TempDir dir;
  const auto path = dir / "header.igs.mha";
  write_bytes(path, "ObjectType = Image\nNDims = 3\nHybridtrackRecording = 1\nHybridtrackSc");
  auto recording = read_recording(path);
  ASSERT_FALSE(recording.has_value());
  EXPECT_EQ(recording.error().code, ErrorCode::Parse);
  EXPECT_THAT(recording.error().message, HasSubstr("header key 'HybridtrackScenario' is missing"));
  write_bytes(path, "Obje");
  EXPECT_THAT(read_recording(path).error().message, HasSubstr("no 'Key = Value' lines"));
}

/// The parsed file of a short recording, for editing.
SequenceFile written_file(const testing::TempDir& dir) {
  const auto path = dir / "edit.igs.mha";
  {
    RecordingWriter writer = create_ok(path, test_info());
    write_session(writer, test_session());
    EXPECT_TRUE(writer.close().has_value());
  }
  auto file = read_sequence_file(path);
  EXPECT_TRUE(file.has_value());
  return file ? *file : SequenceFile{};
}

void set_field(SequenceFile& file, std::size_t frame, std::string_view name, std::string value) {
  for (auto& [field, text] : file.frames[frame].fields) {
    if (field == name) {
      text = std::move(value);
      return;
    }
  }
  ADD_FAILURE() << "no field " << name;
}

TEST(RecordingCorrupt, ErrorsNameTheFileFrameAndField) {
  const testing::TempDir dir;
  const SequenceFile original = written_file(dir);
  struct Case {
    std::size_t frame;
    std::string_view field;
    std::string value;
    std::string_view expected;
  };
  const std::vector<Case> cases{
      {1, "StylusSensor1ToEmError", "abc", "frame 1, field 'StylusSensor1ToEmError': 'abc' is not a number"},
      {0, "Timestamp", "", "frame 0, field 'Timestamp': '' is not a number"},
      {0, "DeviceId", "-1", "frame 0, field 'DeviceId': '-1' is not an unsigned 32-bit integer"},
      {0, "Source", "laser", "frame 0, field 'Source': 'laser' is not a source"},
      {0, "ProbeToOpticalTransform", "1 0 0 0 0 1 0 0 0 0 1 0 0 0 0", "frame 0, field 'ProbeToOpticalTransform': 15"},
      {0, "ProbeToOpticalTransform", "2 0 0 0 0 2 0 0 0 0 2 0 0 0 0 1",
       "frame 0, field 'ProbeToOpticalTransform': not a rigid transform"},
      {3, "NeedleToTrackerFlags", "1.5", "frame 3, field 'NeedleToTrackerFlags'"},
      {0, "DeviceId", "1", "frame 0, field 'StylusToOpticalTransform': 'StylusToOptical' is a sensor of device 0"},
  };
  for (const Case& c : cases) {
    SequenceFile file = original;
    set_field(file, c.frame, c.field, c.value);
    auto recording = recording_from_sequence(file);
    ASSERT_FALSE(recording.has_value()) << c.expected;
    EXPECT_EQ(recording.error().code, ErrorCode::Parse);
    EXPECT_THAT(recording.error().message, HasSubstr(original.source_name + ": " + std::string(c.expected)));
  }

  SequenceFile missing = original;
  missing.frames[2].fields.erase(missing.frames[2].fields.begin() + 6);  // StylusSensor0ToEmTransformStatus
  auto no_status = recording_from_sequence(missing);
  ASSERT_FALSE(no_status.has_value());
  EXPECT_THAT(no_status.error().message,
              HasSubstr("frame 2, field 'StylusSensor0ToEmTransformStatus': no such field in this frame"));

  SequenceFile renamed = original;
  renamed.frames[3].fields[2].first = "ScalpelToTrackerTransform";
  auto unknown = recording_from_sequence(renamed);
  ASSERT_FALSE(unknown.has_value());
  EXPECT_THAT(unknown.error().message, HasSubstr("'ScalpelToTracker' is not the pose of a tool"));

  SequenceFile version = original;
  for (auto& [key, value] : version.header) {
    if (key == "HybridtrackRecording") value = "2";
  }
  auto later = recording_from_sequence(version);
  ASSERT_FALSE(later.has_value());
  EXPECT_THAT(later.error().message, HasSubstr("HybridtrackRecording = '2': not a version this reader knows"));

  SequenceFile tools = original;
  for (auto& [key, value] : tools.header) {
    if (key == "HybridtrackTools") value = "Stylus:0:3;Probe:x:";
  }
  auto bad_tools = recording_from_sequence(tools);
  ASSERT_FALSE(bad_tools.has_value());
  EXPECT_THAT(bad_tools.error().message, HasSubstr("header key 'HybridtrackTools': tool 'Probe:x:': 'x' is not an id"));
}

TEST(RecordingCorrupt, FramesWithoutAKnownEventAreSkippedAndCounted) {
  const testing::TempDir dir;
  SequenceFile file = written_file(dir);
  set_field(file, 1, "HybridtrackEvent", "annotation");  // a later version's event
  file.frames[5].fields.pop_back();                      // no event, not at the end
  auto recording = recording_from_sequence(file);
  ASSERT_TRUE(recording.has_value()) << recording.error().message;
  EXPECT_EQ(recording->skipped_frames, 2u);
  EXPECT_EQ(recording->events.size(), 14u);
  EXPECT_FALSE(recording->truncated);
}

// ---------------------------------------------------------------------------------------
// Importing PLUS files made elsewhere

SequenceFile parse_ok(std::string_view text) {
  auto file = parse_sequence(text, "synthetic.igs.mha");
  EXPECT_TRUE(file.has_value()) << (file ? "" : file.error().message);
  return file ? *file : SequenceFile{};
}

TEST(RecordingImport, SyntheticToolsTrackerAndSkippedFrames) {
  const SequenceFile file = parse_ok(
      "ObjectType = Image\n"
      "Seq_Frame0000_StylusToTrackerTransform = 1 0 0 1 0 1 0 2 0 0 1 3 0 0 0 1\n"
      "Seq_Frame0000_ProbeToTrackerTransform = 1 0 0 4 0 1 0 5 0 0 1 6 0 0 0 1\n"
      "Seq_Frame0000_ProbeToTrackerTransformStatus = OUT_OF_VIEW\n"
      "Seq_Frame0000_StylusTipToStylusTransform = 1 0 0 0 0 1 0 0 0 0 1 -160 0 0 0 1\n"
      "Seq_Frame0000_Timestamp = 3.5\n"
      "Seq_Frame0001_StylusToTrackerTransform = 1 0 0 1 0 1 0 2 0 0 1 3 0 0 0 1\n"  // no Timestamp
      "Seq_Frame0002_ImageStatus = OK\n"                                            // no tool
      "Seq_Frame0002_Timestamp = 3.6\n"
      "Seq_Frame0003_StylusToTrackerTransform = 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0\n"  // not rigid
      "Seq_Frame0003_Timestamp = 3.7\n"
      "ElementDataFile = LOCAL\n");
  auto recording = import_plus_sequence(file);
  ASSERT_TRUE(recording.has_value()) << recording.error().message;
  EXPECT_TRUE(recording->imported);
  EXPECT_EQ(recording->info.reference, "Tracker");
  EXPECT_EQ(recording->info.tools,
            (std::vector<RecordingTool>{{"Probe", 0, {}}, {"Stylus", 1, {}}}));  // StylusTipToStylus is not a tool
  EXPECT_EQ(recording->skipped_frames, 2u);
  ASSERT_EQ(recording->events.size(), 2u);
  const RecordedEvent& first = recording->events[0];
  EXPECT_EQ(first.frame_index, 0u);
  EXPECT_EQ(first.t_s, 3.5);
  ASSERT_EQ(first.samples.size(), 2u);
  EXPECT_EQ(first.samples[0].sensor_id, 0u);
  EXPECT_EQ(first.samples[0].status, TrackingStatus::Missing);
  EXPECT_EQ(first.samples[1].status, TrackingStatus::Ok);  // no status field
  EXPECT_EQ(first.samples[1].source, Source::Optical);
  EXPECT_EQ(first.samples[1].time.device_s, 3.5);
  EXPECT_EQ(first.samples[1].time.host_s, 3.5);
  EXPECT_TRUE(first.samples[1].pose.translation().isApprox(Eigen::Vector3d(1, 2, 3)));
  EXPECT_TRUE(std::isinf(first.samples[1].error_mm));
  EXPECT_TRUE(std::isnan(first.samples[1].device_quality));
  const RecordedEvent& last = recording->events[1];
  EXPECT_EQ(last.frame_index, 3u);
  ASSERT_EQ(last.samples.size(), 1u);
  EXPECT_EQ(last.samples[0].status, TrackingStatus::Invalid);
  EXPECT_TRUE(last.samples[0].pose.matrix().isIdentity(0.0));

  // recording_from_sequence imports a file without the HybridtrackRecording key.
  auto same = recording_from_sequence(file);
  ASSERT_TRUE(same.has_value());
  EXPECT_TRUE(same->imported);
  EXPECT_EQ(same->events.size(), 2u);
}

TEST(RecordingImport, MostCommonTrackerWins) {
  const SequenceFile file = parse_ok(
      "Seq_Frame0000_AToCamera = 1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1\n"
      "Seq_Frame0000_BToCameraTransform = 1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1\n"
      "Seq_Frame0000_ToolToTrackerTransform = 1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1\n"
      "Seq_Frame0000_Timestamp = 0\n");
  auto recording = import_plus_sequence(file);
  ASSERT_TRUE(recording.has_value()) << recording.error().message;
  EXPECT_EQ(recording->info.reference, "Camera");
  EXPECT_EQ(recording->info.tools, (std::vector<RecordingTool>{{"A", 0, {}}, {"B", 1, {}}}));
  ASSERT_EQ(recording->events.size(), 1u);
  EXPECT_EQ(recording->events[0].samples.size(), 2u);
}

TEST(RecordingImport, NoTransformIsNotFoundNamingTheFile) {
  const SequenceFile file =
      parse_ok("ObjectType = Image\nSeq_Frame0000_Timestamp = 1\nSeq_Frame0000_ImageStatus = OK\n");
  auto recording = import_plus_sequence(file);
  ASSERT_FALSE(recording.has_value());
  EXPECT_EQ(recording.error().code, ErrorCode::NotFound);
  EXPECT_THAT(recording.error().message, HasSubstr("synthetic.igs.mha: no transform"));

  const SequenceFile garbage = parse_ok(
      "Seq_Frame0000_ToolToTrackerTransform = 1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1\nSeq_Frame0000_Timestamp = 12:30\n");
  auto bad = import_plus_sequence(garbage);
  ASSERT_FALSE(bad.has_value());
  EXPECT_EQ(bad.error().code, ErrorCode::Parse);
  EXPECT_THAT(bad.error().message, HasSubstr("synthetic.igs.mha: frame 0, field 'Timestamp'"));
}

class RecordingRealData : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = std::filesystem::path(HYBRIDTRACK_REALDATA_DIR) / "pluslibdata" / "TestImages";
    if (!std::filesystem::is_directory(dir_)) GTEST_SKIP() << "no real data in " << dir_;
  }
  std::filesystem::path dir_;
};

TEST_F(RecordingRealData, TransformInterpolationTestEdgeCases) {
  const Recording recording = read_recording_ok(dir_ / "TransformInterpolationTest.igs.mha");
  EXPECT_TRUE(recording.imported);
  EXPECT_FALSE(recording.truncated);
  EXPECT_EQ(recording.skipped_frames, 0u);
  EXPECT_EQ(recording.info.reference, "Tracker");
  // `Stylus` (no Transform suffix, no status) is a tool like the others.
  EXPECT_EQ(recording.info.tools,
            (std::vector<RecordingTool>{{"Probe", 0, {}}, {"Reference", 1, {}}, {"Stylus", 2, {}}}));
  ASSERT_EQ(recording.events.size(), 500u);
  EXPECT_EQ(recording.sample_count(), 1500u);
  EXPECT_EQ(recording.pose_set_count(), 0u);
  std::vector<std::size_t> invalid;
  for (const RecordedEvent& event : recording.events) {
    ASSERT_EQ(event.samples.size(), 3u) << "frame " << event.frame_index;
    for (const Sample& s : event.samples) {
      EXPECT_EQ(s.device_id, 0u);
      EXPECT_EQ(s.source, Source::Optical);
      EXPECT_EQ(s.time.host_s, event.t_s);
      if (s.status != TrackingStatus::Ok) invalid.push_back(event.frame_index * 10 + s.sensor_id);
    }
  }
  // Only the probe (handle 0) of frame 7 is INVALID; the missing status fields read as OK.
  EXPECT_EQ(invalid, (std::vector<std::size_t>{70}));
  EXPECT_EQ(recording.events[7].samples[0].status, TrackingStatus::Invalid);
  EXPECT_DOUBLE_EQ(recording.events[0].t_s, 1898165.1);
  EXPECT_TRUE(recording.events[0].samples[2].pose.matrix().isIdentity(0.0));  // Stylus frame 0
  EXPECT_TRUE(recording.events[1].samples[2].pose.translation().isApprox(Eigen::Vector3d(108.61, 394.414, 1507.33)));

  // The compressed pixel data is never read: other bytes there give the same recording.
  auto raw = read_text_file(dir_ / "TransformInterpolationTest.igs.mha");
  ASSERT_TRUE(raw.has_value());
  const auto pixels = raw->find("ElementDataFile = LOCAL\n") + 24;
  ASSERT_GT(raw->size(), pixels + 100);
  const testing::TempDir tmp;
  write_bytes(tmp / "other_pixels.igs.mha", raw->substr(0, pixels) + std::string(7, '\xff') + "\n = \x01\n");
  const Recording other = read_recording_ok(tmp / "other_pixels.igs.mha");
  EXPECT_EQ(other.info.tools, recording.info.tools);
  expect_same_events(other.events, recording.events);
}

TEST_F(RecordingRealData, EightLandmarkPointsHas1000FramesOfStylusAndReference) {
  const Recording recording = read_recording_ok(dir_ / "EightLandmarkPointsTrackedForPhantomRegistration.igs.mha");
  EXPECT_TRUE(recording.imported);
  EXPECT_EQ(recording.info.tools, (std::vector<RecordingTool>{{"Reference", 0, {}}, {"Stylus", 1, {}}}));
  ASSERT_EQ(recording.events.size(), 1000u);
  for (std::size_t i = 0; i < recording.events.size(); ++i) {
    const RecordedEvent& event = recording.events[i];
    EXPECT_EQ(event.frame_index, i);
    ASSERT_EQ(event.samples.size(), 2u);
    EXPECT_EQ(event.samples[0].status, TrackingStatus::Ok);
    EXPECT_EQ(event.samples[1].status, TrackingStatus::Ok);
    if (i > 0) {
      EXPECT_GT(event.t_s, recording.events[i - 1].t_s) << "frame " << i;
    }
  }
  EXPECT_DOUBLE_EQ(recording.events.front().t_s, 280.4611428572264);
  EXPECT_DOUBLE_EQ(recording.events.back().t_s, 347.0668714287492);
  const Eigen::Vector3d t0 = recording.events.front().samples[1].pose.translation();
  EXPECT_DOUBLE_EQ(t0.x(), 315.55283203125);
}

TEST_F(RecordingRealData, EveryTestImageImports) {
  std::size_t files = 0;
  for (const auto& entry : std::filesystem::directory_iterator(dir_)) {
    const std::string name = entry.path().filename().string();
    if (!name.ends_with(".igs.mha")) continue;
    SCOPED_TRACE(name);
    ++files;
    const Recording recording = read_recording_ok(entry.path());
    EXPECT_TRUE(recording.imported);
    EXPECT_FALSE(recording.truncated);
    EXPECT_FALSE(recording.info.tools.empty());
    EXPECT_FALSE(recording.events.empty());
    EXPECT_EQ(recording.events.size() + recording.skipped_frames, read_sequence_file(entry.path())->frames.size());
  }
  EXPECT_EQ(files, 5u);
}

TEST_F(RecordingRealData, ImportedRecordingWrittenAgainReadsBackTheSame) {
  const Recording imported = read_recording_ok(dir_ / "EightLandmarkPointsTrackedForPhantomRegistration.igs.mha");
  ASSERT_FALSE(imported.events.empty());
  const testing::TempDir tmp;
  const auto path = tmp / "rewritten.igs.mha";
  {
    RecordingWriter writer = create_ok(path, imported.info);
    for (const RecordedEvent& event : imported.events) {
      for (const Sample& s : event.samples) writer.add_sample(s);
    }
    ASSERT_TRUE(writer.close().has_value());
  }
  const Recording back = read_recording_ok(path);
  EXPECT_FALSE(back.imported);
  RecordingInfo info = back.info;
  EXPECT_TRUE(std::isnan(info.utc_start_s));
  info.utc_start_s = imported.info.utc_start_s;
  EXPECT_EQ(info.tools, imported.info.tools);
  EXPECT_EQ(info.reference, imported.info.reference);
  expect_same_events(back.events, imported.events);
}

}  // namespace
}  // namespace hybridtrack::io
