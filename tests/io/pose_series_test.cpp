#include "hybridtrack/io/pose_series.hpp"

#include <fstream>

#include <gtest/gtest.h>

#include "temp_dir.hpp"

namespace hybridtrack::io {
namespace {

void write(const std::filesystem::path& p, const std::string& text) { std::ofstream(p) << text; }

TEST(PoseSeries, QuaternionCsvWithStatusSkipsUnusableRows) {
  auto t = CsvTable::parse("t,tx,ty,tz,qw,qx,qy,qz,status\n"
                           "0.5,1,2,3,1,0,0,0,OK\n"
                           "0.6,1,2,3,1,0,0,0,MISSING\n"
                           "0.7,4,5,6,0,0,0,1,ok\n",
                           "q.csv");
  ASSERT_TRUE(t);
  auto s = pose_series_from_table(*t);
  ASSERT_TRUE(s) << s.error().message;
  ASSERT_EQ(s->poses.size(), 2u);
  EXPECT_EQ(s->skipped, 1u);
  EXPECT_EQ(s->poses[1].time_s, 0.7);
  EXPECT_EQ(s->poses[1].source_index, 2u);
  EXPECT_NEAR(rotation_distance_deg(s->poses[1].T_tracker_tool, Pose::identity()), 180.0, 1e-9);
}

TEST(PoseSeries, MatrixCsv) {
  std::string header = "m00";
  for (int k = 1; k < 16; ++k) header += ",m" + std::to_string(k / 4) + std::to_string(k % 4);
  auto t = CsvTable::parse(header + "\n0,-1,0,10,1,0,0,20,0,0,1,30,0,0,0,1\n", "m.csv");
  ASSERT_TRUE(t);
  auto s = pose_series_from_table(*t);
  ASSERT_TRUE(s) << s.error().message;
  ASSERT_EQ(s->poses.size(), 1u);
  EXPECT_EQ(s->poses[0].T_tracker_tool.translation(), Eigen::Vector3d(10, 20, 30));
  EXPECT_NEAR(rotation_distance_deg(s->poses[0].T_tracker_tool, Pose::identity()), 90.0, 1e-9);
}

TEST(PoseSeries, BadRowsNameTheLine) {
  auto t = CsvTable::parse("tx,ty,tz,qw,qx,qy,qz\n1,2,3,1,0,0,0\n1,2,3,2,0,0,0\n", "bad.csv");
  ASSERT_TRUE(t);
  auto s = pose_series_from_table(*t);
  ASSERT_FALSE(s);
  EXPECT_NE(s.error().message.find("bad.csv: line 3: quaternion"), std::string::npos) << s.error().message;

  auto layout = CsvTable::parse("x,y,z\n", "l.csv");
  ASSERT_TRUE(layout);
  auto l = pose_series_from_table(*layout);
  ASSERT_FALSE(l);
  EXPECT_NE(l.error().message.find("tx,ty,tz,qw,qx,qy,qz or m00..m33"), std::string::npos);

  auto status = CsvTable::parse("tx,ty,tz,qw,qx,qy,qz,status\n1,2,3,1,0,0,0,FINE\n", "s.csv");
  ASSERT_TRUE(status);
  auto st = pose_series_from_table(*status);
  ASSERT_FALSE(st);
  EXPECT_NE(st.error().message.find("'FINE' is not a tracking status"), std::string::npos);
}

TEST(MatrixText, KnownAnswerAndErrors) {
  auto p = parse_matrix_text("1 0 0 5\n0 1 0 6\n0 0 1 7\n0 0 0 1\n", "m.txt");
  ASSERT_TRUE(p);
  EXPECT_EQ(p->translation(), Eigen::Vector3d(5, 6, 7));
  auto few = parse_matrix_text("1 0 0 5 0 1 0 6 0 0 1 7 0 0 0", "few.txt");
  ASSERT_FALSE(few);
  EXPECT_EQ(few.error().message, "few.txt: 15 numbers, a 4x4 matrix needs 16");
  auto many = parse_matrix_text("1 0 0 5 0 1 0 6 0 0 1 7 0 0 0 1 9", "many.txt");
  ASSERT_FALSE(many);
  auto word = parse_matrix_text("1 0 0 5 0 1 0 six 0 0 1 7 0 0 0 1", "w.txt");
  ASSERT_FALSE(word);
  EXPECT_EQ(word.error().message, "w.txt: matrix entry 8 is 'six', not a finite number");
  auto scaled = parse_matrix_text("2 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1", "s.txt");
  ASSERT_FALSE(scaled);
  EXPECT_NE(scaled.error().message.find("s.txt: rotation is not orthonormal"), std::string::npos);
}

TEST(PoseSeries, FolderOfMatrixFilesInNameOrder) {
  testing::TempDir dir;
  write(dir / "b.txt", "1 0 0 2\n0 1 0 0\n0 0 1 0\n0 0 0 1\n");
  write(dir / "a.txt", "1 0 0 1\n0 1 0 0\n0 0 1 0\n0 0 0 1\n");
  write(dir / ".hidden", "garbage");
  auto s = read_pose_series(dir.path());
  ASSERT_TRUE(s) << s.error().message;
  ASSERT_EQ(s->poses.size(), 2u);
  EXPECT_EQ(s->poses[0].T_tracker_tool.translation().x(), 1.0);
  EXPECT_EQ(s->poses[1].T_tracker_tool.translation().x(), 2.0);
  write(dir / "c.txt", "not a matrix");
  auto bad = read_pose_series(dir.path());
  ASSERT_FALSE(bad);
  EXPECT_NE(bad.error().message.find("c.txt"), std::string::npos);
}

TEST(PoseSeries, CsvWriteReadRoundTrip) {
  testing::TempDir dir;
  PoseSeries series;
  for (int i = 0; i < 5; ++i) {
    const Pose p = *Pose::from_rotation_vector(Eigen::Vector3d(0.1 * i, -0.2, 0.3), Eigen::Vector3d(i, 2.0 / 3.0, -9));
    series.poses.push_back(TimedPose{p, 0.01 * i, static_cast<std::size_t>(i)});
  }
  ASSERT_TRUE(write_pose_series_csv(dir / "poses.csv", series));
  auto back = read_pose_series(dir / "poses.csv");
  ASSERT_TRUE(back) << back.error().message;
  ASSERT_EQ(back->poses.size(), 5u);
  for (int i = 0; i < 5; ++i) {
    EXPECT_EQ(back->poses[i].time_s, series.poses[i].time_s);
    EXPECT_LT(translation_distance_mm(back->poses[i].T_tracker_tool, series.poses[i].T_tracker_tool), 1e-12);
    EXPECT_LT(rotation_distance_rad(back->poses[i].T_tracker_tool, series.poses[i].T_tracker_tool), 1e-12);
  }
}

TEST(PoseSeries, SequenceFileNeedsATransformNameWhenSeveral) {
  testing::TempDir dir;
  write(dir / "s.igs.mha",
        "ObjectType = Image\nNDims = 3\n"
        "Seq_Frame0000_AToBTransform = 1 0 0 1 0 1 0 2 0 0 1 3 0 0 0 1\n"
        "Seq_Frame0000_AToBTransformStatus = OK\n"
        "Seq_Frame0000_CToBTransform = 1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1\n"
        "Seq_Frame0000_Timestamp = 4.5\n"
        "Seq_Frame0001_AToBTransform = 1 0 0 1 0 1 0 2 0 0 1 3 0 0 0 1\n"
        "Seq_Frame0001_AToBTransformStatus = INVALID\n"
        "Seq_Frame0001_Timestamp = 4.6\n"
        "ElementDataFile = LOCAL\n");
  auto ambiguous = read_pose_series(dir / "s.igs.mha");
  ASSERT_FALSE(ambiguous);
  EXPECT_NE(ambiguous.error().message.find("AToB, CToB"), std::string::npos) << ambiguous.error().message;
  auto s = read_pose_series(dir / "s.igs.mha", PoseSeriesOptions{"AToB"});
  ASSERT_TRUE(s) << s.error().message;
  ASSERT_EQ(s->poses.size(), 1u);
  EXPECT_EQ(s->skipped, 1u);
  EXPECT_EQ(s->poses[0].time_s, 4.5);
  auto none = read_pose_series(dir / "s.igs.mha", PoseSeriesOptions{"StylusToTracker"});
  ASSERT_FALSE(none);
  EXPECT_NE(none.error().message.find("'StylusToTracker'"), std::string::npos) << none.error().message;
  EXPECT_NE(none.error().message.find("AToB, CToB"), std::string::npos) << none.error().message;
}

TEST(PoseSeries, MissingPath) {
  auto s = read_pose_series("/no/such/poses.csv");
  ASSERT_FALSE(s);
  EXPECT_EQ(s.error().code, ErrorCode::NotFound);
}

TEST(PoseSeries, RealBardPivotFolder) {
  const std::filesystem::path dir = std::filesystem::path(HYBRIDTRACK_REALDATA_DIR) / "bard_pivot/PivotCalibration";
  if (!std::filesystem::is_directory(dir)) GTEST_SKIP() << "real data not present: " << dir;
  auto s = read_pose_series(dir);
  ASSERT_TRUE(s) << s.error().message;
  EXPECT_EQ(s->poses.size(), 1151u);
}

}  // namespace
}  // namespace hybridtrack::io
