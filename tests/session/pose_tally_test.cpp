#include "hybridtrack/session/pose_tally.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <sstream>
#include <string>

#include "hybridtrack/session/pose_csv_writer.hpp"
#include "io/temp_dir.hpp"

namespace hybridtrack::session {
namespace {

/// Tool k is truly at (10 k, 0, 0) at every time.
class FixedTruth final : public TruthSource {
 public:
  void true_poses(double, std::span<Pose> out) const override {
    for (std::size_t k = 0; k < out.size(); ++k) {
      out[k] = *Pose::from_rotation_vector(Eigen::Vector3d::Zero(), Eigen::Vector3d(10.0 * double(k), 0.0, 0.0));
    }
  }
};

ToolPose pose(std::uint32_t tool, double t, double x_mm, TrackingStatus status, double bound_mm) {
  ToolPose p;
  p.tool = tool;
  p.t_s = t;
  p.T_ref_tool = *Pose::from_rotation_vector(Eigen::Vector3d::Zero(), Eigen::Vector3d(x_mm, 0.0, 0.0));
  p.status = status;
  p.source = Source::Optical;
  p.error_bound_mm = bound_mm;
  p.age_s = 0.0;
  return p;
}

TEST(PoseTally, CountsOkPosesAndJudgesThemAgainstTheTruth) {
  const FixedTruth truth;
  PoseTally tally(2, 2.0, &truth);
  EXPECT_TRUE(tally.has_truth());
  // Tool 0 Ok 0.5 mm off (bound 1); tool 1 Ok 3 mm off (bound 1, above the 2 mm limit).
  const ToolPose a[] = {pose(0, 1.0, 0.5, TrackingStatus::Ok, 1.0), pose(1, 1.0, 13.0, TrackingStatus::Ok, 1.0)};
  const auto judged = tally.add(a);
  ASSERT_EQ(judged.size(), 2u);
  EXPECT_DOUBLE_EQ(judged[0].error_mm, 0.5);
  EXPECT_DOUBLE_EQ(judged[1].error_mm, 3.0);
  // A second set: tool 0 Uncertain (not Ok: no error figures), tool 1 Ok on the truth.
  const ToolPose b[] = {pose(0, 2.0, 9.0, TrackingStatus::Uncertain, 1.0), pose(1, 2.0, 10.0, TrackingStatus::Ok, 1.0)};
  (void)tally.add(b);
  const std::vector<ToolTally> t = tally.snapshot();
  EXPECT_EQ(t[0].served, 2u);
  EXPECT_EQ(t[0].ok, 1u);
  EXPECT_DOUBLE_EQ(t[0].ok_share(), 0.5);
  EXPECT_DOUBLE_EQ(t[0].ok_error_max, 0.5);
  EXPECT_EQ(t[0].ok_above_bound, 0u);
  EXPECT_EQ(t[0].last.pose.status, TrackingStatus::Uncertain);
  EXPECT_EQ(t[0].by_source[static_cast<std::size_t>(Source::Optical)], 2u);
  EXPECT_DOUBLE_EQ(t[0].first_t, 1.0);
  EXPECT_DOUBLE_EQ(t[0].last_t, 2.0);
  EXPECT_EQ(t[1].ok, 2u);
  EXPECT_EQ(t[1].ok_above_bound, 1u);
  EXPECT_EQ(t[1].ok_above_limit, 1u);
  EXPECT_DOUBLE_EQ(t[1].ok_error_mean_mm(true), 1.5);
}

TEST(PoseTally, WithoutTruthThereAreNoErrors) {
  PoseTally tally(1, 2.0, nullptr);
  EXPECT_FALSE(tally.has_truth());
  const ToolPose a[] = {pose(0, 1.0, 123.0, TrackingStatus::Ok, 1.0)};
  const auto judged = tally.add(a);
  EXPECT_TRUE(std::isnan(judged[0].error_mm));
  const ToolTally t = tally.snapshot()[0];
  EXPECT_EQ(t.ok, 1u);
  EXPECT_EQ(t.ok_above_bound, 0u);
  EXPECT_TRUE(std::isnan(t.ok_error_mean_mm(false)));
}

TEST(PoseCsvWriter, WritesOneRowPerPoseAndNamesTheTool) {
  const io::testing::TempDir dir;
  const std::string path = (dir.path() / "poses.csv").string();
  auto writer = PoseCsvWriter::open(path, {"Reference", "Stylus"}, true);
  ASSERT_TRUE(writer) << writer.error().message;
  (*writer)->push({pose(1, 0.5, 12.25, TrackingStatus::Ok, 0.8), 0.125});
  (*writer)->push({pose(0, 0.5, 0.0, TrackingStatus::Missing, 0.0), std::nan("")});
  ASSERT_TRUE((*writer)->close());
  std::ifstream in(path);
  std::stringstream text;
  text << in.rdbuf();
  EXPECT_EQ(text.str(),
            "t,tool,source,status,x,y,z,qw,qx,qy,qz,error_bound_mm,age_s,flags,true_error_mm\n"
            "0.500000,Stylus,optical,OK,12.2500,0.0000,0.0000,1.0000000,0.0000000,0.0000000,0.0000000,0.8000,0.0000,0,"
            "0.1250\n"
            "0.500000,Reference,optical,MISSING,0.0000,0.0000,0.0000,1.0000000,0.0000000,0.0000000,0.0000000,0.0000,"
            "0.0000,0,nan\n");
  EXPECT_TRUE((*writer)->close());  // idempotent
}

TEST(PoseCsvWriter, AnUnwritablePathIsNamed) {
  auto writer = PoseCsvWriter::open("/nonexistent/dir/poses.csv", {"Stylus"}, false);
  ASSERT_FALSE(writer);
  EXPECT_EQ(writer.error().message, "cannot open /nonexistent/dir/poses.csv for writing");
}

}  // namespace
}  // namespace hybridtrack::session
