#include "hybridtrack/session/session_outputs.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "io/temp_dir.hpp"

namespace hybridtrack::session {
namespace {

io::RecordingInfo one_tool_info() {
  io::RecordingInfo info;
  info.mode = "fused";
  info.tools.push_back(io::RecordingTool{"Stylus", 1u, {}});
  return info;
}

TEST(SessionOutputs, RecordsEverySampleAndPoseSetLosslessly) {
  const io::testing::TempDir dir;
  const std::string path = (dir.path() / "rec.igs.mha").string();
  ServerConfig server;
  server.enabled = false;
  auto out = SessionOutputs::start(server, {"StylusToTracker"}, 0.0, path, one_tool_info(), true);
  ASSERT_TRUE(out) << out.error().message;
  EXPECT_EQ((*out)->port(), 0);
  for (int k = 0; k < 300; ++k) {
    Sample s;
    s.device_id = 0;
    s.sensor_id = 1;
    s.source = Source::Optical;
    s.status = TrackingStatus::Ok;
    s.time = {0.02 * k, 0.02 * k};
    s.error_mm = 0.25;
    (*out)->on_sample(s);
    ToolPose p;
    p.tool = 0;
    p.t_s = 0.02 * k;
    p.status = TrackingStatus::Ok;
    p.source = Source::Optical;
    p.error_bound_mm = 0.5;
    (*out)->on_poses(std::span<const ToolPose>(&p, 1));
  }
  ASSERT_TRUE((*out)->stop());
  const OutputFigures f = (*out)->figures();
  EXPECT_EQ(f.record_unwritten, 0u);
  EXPECT_EQ(f.record_dropped, 0u);
  EXPECT_THAT(recorded_text(f), ::testing::HasSubstr("frames to " + path));
  auto back = io::read_recording(path);
  ASSERT_TRUE(back) << back.error().message;
  EXPECT_EQ(back->sample_count(), 300u);
  EXPECT_EQ(back->pose_set_count(), 300u);
  EXPECT_TRUE((*out)->stop());  // idempotent
}

TEST(SessionOutputs, AnUnwritableRecordingIsNamed) {
  ServerConfig server;
  server.enabled = false;
  auto out = SessionOutputs::start(server, {"StylusToTracker"}, 0.0, "/nonexistent/dir/rec.igs.mha", one_tool_info(),
                                   false);
  ASSERT_FALSE(out);
  EXPECT_THAT(out.error().message, ::testing::HasSubstr("output.record"));
  EXPECT_THAT(out.error().message, ::testing::HasSubstr("/nonexistent/dir/rec.igs.mha"));
}

TEST(SessionOutputs, ServesOnAnyFreePort) {
  ServerConfig server;
  server.port = 0;
  auto out = SessionOutputs::start(server, {"StylusToTracker"}, 0.0, "", one_tool_info(), false);
  ASSERT_TRUE(out) << out.error().message;
  EXPECT_GT((*out)->port(), 0);
  ASSERT_TRUE((*out)->stop());
  EXPECT_TRUE((*out)->figures().server.has_value());
}

}  // namespace
}  // namespace hybridtrack::session
