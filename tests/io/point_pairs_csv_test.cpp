#include "hybridtrack/io/point_pairs_csv.hpp"

#include <fstream>

#include <gtest/gtest.h>

#include "temp_dir.hpp"

namespace hybridtrack::io {
namespace {

TEST(PointPairsCsv, ReadsColumnsInAnyOrderIgnoringExtras) {
  auto t = CsvTable::parse("id,fixed_x,fixed_y,fixed_z,moving_z,moving_y,moving_x,weight\n"
                           "a,1,2,3,6,5,4,0.5\n",
                           "p.csv");
  ASSERT_TRUE(t);
  auto p = point_pairs_from_table(*t);
  ASSERT_TRUE(p) << p.error().message;
  ASSERT_EQ(p->moving.size(), 1u);
  EXPECT_EQ(p->moving[0], Eigen::Vector3d(4, 5, 6));
  EXPECT_EQ(p->fixed[0], Eigen::Vector3d(1, 2, 3));
  EXPECT_EQ(p->weights, std::vector<double>{0.5});
}

TEST(PointPairsCsv, ErrorsNameLineAndColumn) {
  auto t = CsvTable::parse("moving_x,moving_y,moving_z,fixed_x,fixed_y,fixed_z\n1,2,3,4,5,6\n1,2,3,4,x,6\n", "p.csv");
  ASSERT_TRUE(t);
  auto p = point_pairs_from_table(*t);
  ASSERT_FALSE(p);
  EXPECT_EQ(p.error().message, "p.csv: line 3, column 'fixed_y': 'x' is not a finite number");

  auto missing = CsvTable::parse("moving_x,moving_y,moving_z,fixed_x,fixed_y\n", "m.csv");
  ASSERT_TRUE(missing);
  auto q = point_pairs_from_table(*missing);
  ASSERT_FALSE(q);
  EXPECT_NE(q.error().message.find("missing column 'fixed_z'"), std::string::npos);

  auto negative = CsvTable::parse("moving_x,moving_y,moving_z,fixed_x,fixed_y,fixed_z,weight\n1,2,3,4,5,6,-1\n", "w.csv");
  ASSERT_TRUE(negative);
  auto w = point_pairs_from_table(*negative);
  ASSERT_FALSE(w);
  EXPECT_NE(w.error().message.find("line 2, column 'weight': -1 is negative"), std::string::npos);
}

TEST(PointPairsCsv, WriteReadRoundTripIsExact) {
  testing::TempDir dir;
  PointPairs pairs;
  pairs.moving = {{0.1, -2.0 / 3.0, 1e-12}, {123456.789, 0, -5}};
  pairs.fixed = {{1.0 / 7.0, 2, 3}, {4, 5, 6}};
  pairs.weights = {1.0, 0.25};
  ASSERT_TRUE(write_point_pairs_csv(dir / "pairs.csv", pairs));
  auto back = read_point_pairs_csv(dir / "pairs.csv");
  ASSERT_TRUE(back) << back.error().message;
  EXPECT_EQ(back->moving, pairs.moving);
  EXPECT_EQ(back->fixed, pairs.fixed);
  EXPECT_EQ(back->weights, pairs.weights);
}

TEST(PointPairsCsv, WriteRefusesUnpairedInputAndLeavesNoFile) {
  testing::TempDir dir;
  PointPairs pairs;
  pairs.moving = {{0, 0, 0}};
  auto w = write_point_pairs_csv(dir / "bad.csv", pairs);
  ASSERT_FALSE(w);
  EXPECT_FALSE(std::filesystem::exists(dir / "bad.csv"));
}

TEST(TextFile, AtomicWriteReplacesAndLeavesNoTemporaryFiles) {
  testing::TempDir dir;
  ASSERT_TRUE(write_text_file_atomic(dir / "a.txt", "first"));
  ASSERT_TRUE(write_text_file_atomic(dir / "a.txt", "second"));
  EXPECT_EQ(*read_text_file(dir / "a.txt"), "second");
  std::size_t files = 0;
  for ([[maybe_unused]] const auto& e : std::filesystem::directory_iterator(dir.path())) ++files;
  EXPECT_EQ(files, 1u);
  auto bad = write_text_file_atomic(dir / "no-such-dir" / "a.txt", "x");
  ASSERT_FALSE(bad);
  EXPECT_EQ(bad.error().code, ErrorCode::Io);
  EXPECT_NE(bad.error().message.find("no-such-dir"), std::string::npos);
}

}  // namespace
}  // namespace hybridtrack::io
