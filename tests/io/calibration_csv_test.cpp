#include "hybridtrack/io/calibration_csv.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <limits>
#include <string>
#include <vector>

#include "temp_dir.hpp"

namespace hybridtrack::io {
namespace {

using ::testing::HasSubstr;

CsvTable pairs_table(const std::string& text, const std::string& name = "pairs.csv") {
  auto t = CsvTable::parse(text, name);
  EXPECT_TRUE(t) << t.error().message;
  return t ? *t : CsvTable();
}

/// A selection of rows by sensor only.
PairSelection sensors(std::vector<std::string> names) {
  PairSelection select;
  select.sensors = std::move(names);
  return select;
}

/// A selection of rows by time only.
PairSelection time_range(double from_s, double to_s) {
  PairSelection select;
  select.t_from_s = from_s;
  select.t_to_s = to_s;
  return select;
}

/// Rotation of `q` to `expected` (rad), sign-insensitive.
double angle_between(const Eigen::Quaterniond& q, const Eigen::Quaterniond& expected) {
  return q.angularDistance(expected);
}

// --- calibration pairs --------------------------------------------------------------------

TEST(CalibrationPairsCsv, PositionsOnlyInAnyColumnOrder) {
  auto p =
      calibration_pairs_from_table(pairs_table("opt_z,em_x,em_y,em_z,opt_x,opt_y\n"
                                               "6,1,2,3,4,5\n"
                                               "# a comment\n"
                                               "-6.5,-1,-2,-3,-4,-5\n"));
  ASSERT_TRUE(p) << p.error().message;
  ASSERT_EQ(p->size(), 2u);
  EXPECT_EQ(p->p_em[0], Eigen::Vector3d(1, 2, 3));
  EXPECT_EQ(p->p_opt[0], Eigen::Vector3d(4, 5, 6));
  EXPECT_EQ(p->p_em[1], Eigen::Vector3d(-1, -2, -3));
  EXPECT_EQ(p->p_opt[1], Eigen::Vector3d(-4, -5, -6.5));
  EXPECT_FALSE(p->has_orientation());
  EXPECT_TRUE(p->q_em.empty());
  EXPECT_TRUE(p->q_opt.empty());
  EXPECT_TRUE(p->sensor.empty());
  EXPECT_EQ(p->line, (std::vector<std::size_t>{2, 4}));
}

TEST(CalibrationPairsCsv, AllEightOrientationColumnsGiveOrientations) {
  // 0.7071 has 4 decimals: within the text tolerance, and normalised on reading.
  auto p =
      calibration_pairs_from_table(pairs_table("em_x,em_y,em_z,opt_x,opt_y,opt_z,"
                                               "em_qw,em_qx,em_qy,em_qz,opt_qw,opt_qx,opt_qy,opt_qz\n"
                                               "1,2,3,4,5,6,1,0,0,0,0.7071,0,0,0.7071\n"
                                               "1,2,3,4,5,6,0,1,0,0,0.5,0.5,0.5,0.5\n"));
  ASSERT_TRUE(p) << p.error().message;
  ASSERT_TRUE(p->has_orientation());
  ASSERT_EQ(p->q_em.size(), 2u);
  ASSERT_EQ(p->q_opt.size(), 2u);
  EXPECT_LT(angle_between(p->q_em[0], Eigen::Quaterniond::Identity()), 1e-12);
  EXPECT_LT(angle_between(p->q_opt[0], Eigen::Quaterniond(Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitZ()))),
            1e-12);
  EXPECT_NEAR(p->q_opt[0].norm(), 1.0, 1e-15);
  // Scalar first: (w, x, y, z) = (0, 1, 0, 0) is a half turn about x.
  EXPECT_LT(angle_between(p->q_em[1], Eigen::Quaterniond(Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX()))), 1e-12);
  EXPECT_EQ(p->q_opt[1].w(), 0.5);
}

TEST(CalibrationPairsCsv, OrientationIsUsedOnlyWhenAllEightColumnsArePresent) {
  // The EM orientation alone (and a partial optical one) is ignored, even when it is not a unit quaternion.
  auto p =
      calibration_pairs_from_table(pairs_table("em_x,em_y,em_z,opt_x,opt_y,opt_z,em_qw,em_qx,em_qy,em_qz,opt_qw\n"
                                               "1,2,3,4,5,6,2,0,0,0,1\n"));
  ASSERT_TRUE(p) << p.error().message;
  EXPECT_FALSE(p->has_orientation());
  EXPECT_TRUE(p->q_opt.empty());
  EXPECT_EQ(p->size(), 1u);
}

TEST(CalibrationPairsCsv, ExtraColumnsAreIgnored) {
  auto p =
      calibration_pairs_from_table(pairs_table("t,note,em_x,em_y,em_z,quality,opt_x,opt_y,opt_z,em_qw\n"
                                               "0.5,left side,1,2,3,bad,4,5,6,x\n"));
  ASSERT_TRUE(p) << p.error().message;
  ASSERT_EQ(p->size(), 1u);
  EXPECT_EQ(p->p_em[0], Eigen::Vector3d(1, 2, 3));
  EXPECT_EQ(p->p_opt[0], Eigen::Vector3d(4, 5, 6));
}

TEST(CalibrationPairsCsv, SensorColumnIsKeptPerRow) {
  auto p =
      calibration_pairs_from_table(pairs_table("sensor,em_x,em_y,em_z,opt_x,opt_y,opt_z\n"
                                               "stylus,1,2,3,4,5,6\n"
                                               "reference,7,8,9,10,11,12\n"));
  ASSERT_TRUE(p) << p.error().message;
  EXPECT_EQ(p->sensor, (std::vector<std::string>{"stylus", "reference"}));
}

TEST(CalibrationPairsCsv, SensorFilterKeepsOnlyTheNamedSensorsRows) {
  const CsvTable t = pairs_table(
      "sensor,em_x,em_y,em_z,opt_x,opt_y,opt_z\n"
      "stylus,1,2,3,4,5,6\n"
      "reference,7,8,9,10,11,12\n"
      "stylus,13,14,15,16,17,18\n"
      "probe,x,x,x,x,x,x\n");  // never parsed: filtered out
  auto stylus = calibration_pairs_from_table(t, sensors({"stylus"}));
  ASSERT_TRUE(stylus) << stylus.error().message;
  ASSERT_EQ(stylus->size(), 2u);
  EXPECT_EQ(stylus->p_em[1], Eigen::Vector3d(13, 14, 15));
  EXPECT_EQ(stylus->sensor, (std::vector<std::string>{"stylus", "stylus"}));
  EXPECT_EQ(stylus->line, (std::vector<std::size_t>{2, 4}));
  auto two = calibration_pairs_from_table(t, sensors({"reference", "stylus"}));
  ASSERT_TRUE(two) << two.error().message;
  EXPECT_EQ(two->size(), 3u);
  auto unfiltered = calibration_pairs_from_table(t);
  ASSERT_FALSE(unfiltered);  // without the filter the 'probe' row is read
  EXPECT_THAT(unfiltered.error().message, HasSubstr("line 5"));
}

TEST(CalibrationPairsCsv, SensorFilterLeavingNoRowsNamesTheSensor) {
  auto p = calibration_pairs_from_table(pairs_table("sensor,em_x,em_y,em_z,opt_x,opt_y,opt_z\nstylus,1,2,3,4,5,6\n"),
                                        sensors({"needle"}));
  ASSERT_FALSE(p);
  EXPECT_THAT(p.error().message, HasSubstr("needle"));
  EXPECT_THAT(p.error().message, HasSubstr("pairs.csv"));
}

TEST(CalibrationPairsCsv, SensorFilterWithoutASensorColumnIsAnError) {
  auto p =
      calibration_pairs_from_table(pairs_table("em_x,em_y,em_z,opt_x,opt_y,opt_z\n1,2,3,4,5,6\n"), sensors({"stylus"}));
  ASSERT_FALSE(p);
  EXPECT_THAT(p.error().message, HasSubstr("'sensor' column"));
}

TEST(CalibrationPairsCsv, TimeRangeKeepsRowsWithinItInclusive) {
  const CsvTable t = pairs_table(
      "t,sensor,em_x,em_y,em_z,opt_x,opt_y,opt_z\n"
      "0.0,stylus,1,1,1,1,1,1\n"
      "1.0,stylus,2,2,2,2,2,2\n"
      "2.0,reference,3,3,3,3,3,3\n"
      "3.0,stylus,4,4,4,4,4,4\n");
  auto middle = calibration_pairs_from_table(t, time_range(1.0, 2.0));
  ASSERT_TRUE(middle) << middle.error().message;
  ASSERT_EQ(middle->size(), 2u);
  EXPECT_EQ(middle->line, (std::vector<std::size_t>{3, 4}));
  PairSelection from_one = time_range(1.0, std::numeric_limits<double>::infinity());
  auto open_ended = calibration_pairs_from_table(t, from_one);
  ASSERT_TRUE(open_ended) << open_ended.error().message;
  EXPECT_EQ(open_ended->size(), 3u);
  from_one.sensors = {"stylus"};  // both selections apply
  auto both = calibration_pairs_from_table(t, from_one);
  ASSERT_TRUE(both) << both.error().message;
  EXPECT_EQ(both->line, (std::vector<std::size_t>{3, 5}));
  auto none = calibration_pairs_from_table(t, time_range(5.0, 6.0));
  ASSERT_FALSE(none);
  EXPECT_THAT(none.error().message, HasSubstr("no calibration pairs"));
  EXPECT_THAT(none.error().message, HasSubstr("t in [5, 6]"));
}

TEST(CalibrationPairsCsv, TimeRangeWithoutATColumnIsAnError) {
  auto p = calibration_pairs_from_table(pairs_table("em_x,em_y,em_z,opt_x,opt_y,opt_z\n1,2,3,4,5,6\n"),
                                        time_range(0.0, 1.0));
  ASSERT_FALSE(p);
  EXPECT_EQ(p.error().code, ErrorCode::NotFound);
  EXPECT_THAT(p.error().message, HasSubstr("'t' column"));
}

TEST(CalibrationPairsCsv, NoRowsIsAnError) {
  auto p = calibration_pairs_from_table(pairs_table("em_x,em_y,em_z,opt_x,opt_y,opt_z\n"));
  ASSERT_FALSE(p);
  EXPECT_THAT(p.error().message, HasSubstr("no calibration pairs"));
}

TEST(CalibrationPairsCsv, NonUnitQuaternionNamesTheLineAndColumns) {
  auto p =
      calibration_pairs_from_table(pairs_table("em_x,em_y,em_z,opt_x,opt_y,opt_z,"
                                               "em_qw,em_qx,em_qy,em_qz,opt_qw,opt_qx,opt_qy,opt_qz\n"
                                               "1,2,3,4,5,6,1,0,0,0,1,0,0,0\n"
                                               "1,2,3,4,5,6,1,0,0,0,0.9,0.1,0,0\n"));
  ASSERT_FALSE(p);
  EXPECT_EQ(p.error().code, ErrorCode::Parse);
  EXPECT_THAT(p.error().message, HasSubstr("pairs.csv: line 3"));
  EXPECT_THAT(p.error().message, HasSubstr("'opt_qw'..'opt_qz'"));
  EXPECT_THAT(p.error().message, HasSubstr("norm"));
}

TEST(CalibrationPairsCsv, MissingColumnIsListed) {
  auto p = calibration_pairs_from_table(pairs_table("em_x,em_y,em_z,opt_x,opt_y\n1,2,3,4,5\n"));
  ASSERT_FALSE(p);
  EXPECT_EQ(p.error().code, ErrorCode::NotFound);
  EXPECT_THAT(p.error().message, HasSubstr("missing column 'opt_z'"));
  auto q = calibration_pairs_from_table(pairs_table("em_y,em_z,opt_x,opt_y,opt_z\n2,3,4,5,6\n"));
  ASSERT_FALSE(q);
  EXPECT_THAT(q.error().message, HasSubstr("missing column 'em_x'"));
}

TEST(CalibrationPairsCsv, BadNumberNamesLineAndColumn) {
  auto p = calibration_pairs_from_table(pairs_table("em_x,em_y,em_z,opt_x,opt_y,opt_z\n1,2,3,4,5,6\n1,2,3,4,nan,6\n"));
  ASSERT_FALSE(p);
  EXPECT_THAT(p.error().message, HasSubstr("line 3, column 'opt_y'"));
}

TEST(CalibrationPairsCsv, ReadsAFileNamingItInErrors) {
  testing::TempDir dir;
  const auto path = dir / "pairs.csv";
  {
    std::ofstream out(path);
    out << "sensor,em_x,em_y,em_z,opt_x,opt_y,opt_z\nstylus,1,2,3,4,5,6\n";
  }
  auto p = read_calibration_pairs(path, sensors({"stylus"}));
  ASSERT_TRUE(p) << p.error().message;
  EXPECT_EQ(p->size(), 1u);
  auto none = read_calibration_pairs(path, sensors({"needle"}));
  ASSERT_FALSE(none);
  EXPECT_THAT(none.error().message, HasSubstr(path.string()));
  auto missing = read_calibration_pairs(dir / "absent.csv");
  ASSERT_FALSE(missing);
  EXPECT_EQ(missing.error().code, ErrorCode::Io);
}

// --- EM readings --------------------------------------------------------------------------

TEST(EmReadingsCsv, PositionsWithoutOrientation) {
  auto r = em_readings_from_table(pairs_table("t,em_x,em_y,em_z,extra\n0.0,1,2,3,a\n0.025,4,5,6,b\n", "em.csv"));
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_EQ(r->t_s, (std::vector<double>{0.0, 0.025}));
  ASSERT_EQ(r->p_em.size(), 2u);
  EXPECT_EQ(r->p_em[1], Eigen::Vector3d(4, 5, 6));
  EXPECT_TRUE(r->q_em.empty());
  EXPECT_EQ(r->line, (std::vector<std::size_t>{2, 3}));
}

TEST(EmReadingsCsv, PositionsWithOrientation) {
  auto r = em_readings_from_table(
      pairs_table("t,em_x,em_y,em_z,em_qw,em_qx,em_qy,em_qz\n0.5,1,2,3,0.7071,0.7071,0,0\n", "em.csv"));
  ASSERT_TRUE(r) << r.error().message;
  ASSERT_EQ(r->q_em.size(), 1u);
  EXPECT_LT(angle_between(r->q_em[0], Eigen::Quaterniond(Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitX()))),
            1e-12);
  EXPECT_NEAR(r->q_em[0].norm(), 1.0, 1e-15);
}

TEST(EmReadingsCsv, ErrorsNameTheLineAndColumn) {
  auto bad_q =
      em_readings_from_table(pairs_table("t,em_x,em_y,em_z,em_qw,em_qx,em_qy,em_qz\n0,1,2,3,1,1,0,0\n", "em.csv"));
  ASSERT_FALSE(bad_q);
  EXPECT_THAT(bad_q.error().message, HasSubstr("em.csv: line 2"));
  EXPECT_THAT(bad_q.error().message, HasSubstr("'em_qw'..'em_qz'"));
  auto no_t = em_readings_from_table(pairs_table("em_x,em_y,em_z\n1,2,3\n", "em.csv"));
  ASSERT_FALSE(no_t);
  EXPECT_THAT(no_t.error().message, HasSubstr("missing column 't'"));
  auto bad_t = em_readings_from_table(pairs_table("t,em_x,em_y,em_z\nnow,1,2,3\n", "em.csv"));
  ASSERT_FALSE(bad_t);
  EXPECT_THAT(bad_t.error().message, HasSubstr("column 't'"));
}

// --- hand-eye pose pairs ------------------------------------------------------------------

constexpr const char* kHandEyeHeader = "em_x,em_y,em_z,em_qw,em_qx,em_qy,em_qz,opt_x,opt_y,opt_z,opt_qw,opt_qx,opt_qy,opt_qz";

TEST(HandEyePairsCsv, ReadsBothPosesOfEachRow) {
  auto h =
      hand_eye_pairs_from_table(pairs_table(std::string(kHandEyeHeader) + "\n1,2,3,1,0,0,0,10,20,30,0.7071,0,0.7071,0\n"
                                                                          "4,5,6,0,0,0,1,40,50,60,1,0,0,0\n",
                                            "handeye.csv"));
  ASSERT_TRUE(h) << h.error().message;
  ASSERT_EQ(h->T_em_sensor.size(), 2u);
  ASSERT_EQ(h->T_opt_marker.size(), 2u);
  EXPECT_EQ(h->T_em_sensor[0].translation(), Eigen::Vector3d(1, 2, 3));
  EXPECT_EQ(h->T_opt_marker[0].translation(), Eigen::Vector3d(10, 20, 30));
  EXPECT_LT(angle_between(h->T_em_sensor[0].rotation(), Eigen::Quaterniond::Identity()), 1e-12);
  EXPECT_LT(angle_between(h->T_opt_marker[0].rotation(),
                          Eigen::Quaterniond(Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitY()))),
            1e-12);
  EXPECT_LT(angle_between(h->T_em_sensor[1].rotation(),
                          Eigen::Quaterniond(Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitZ()))),
            1e-12);
  EXPECT_EQ(h->line, (std::vector<std::size_t>{2, 3}));
}

TEST(HandEyePairsCsv, RequiresAllFourteenColumns) {
  const std::vector<std::string> columns{"em_x",  "em_y",  "em_z",   "em_qw",  "em_qx",  "em_qy",  "em_qz",
                                         "opt_x", "opt_y", "opt_z", "opt_qw", "opt_qx", "opt_qy", "opt_qz"};
  for (std::size_t drop = 0; drop < columns.size(); ++drop) {
    std::string header;
    std::string row;
    for (std::size_t c = 0; c < columns.size(); ++c) {
      if (c == drop) continue;
      header += (header.empty() ? "" : ",") + columns[c];
      row += row.empty() ? "1" : ",1";
    }
    header += '\n';
    header += row;
    header += '\n';
    auto h = hand_eye_pairs_from_table(pairs_table(header, "handeye.csv"));
    ASSERT_FALSE(h) << "without " << columns[drop];
    EXPECT_EQ(h.error().code, ErrorCode::NotFound);
    EXPECT_THAT(h.error().message, HasSubstr("missing column '" + columns[drop] + "'"));
  }
}

TEST(HandEyePairsCsv, NonUnitQuaternionIsNamed) {
  auto h = hand_eye_pairs_from_table(
      pairs_table(std::string(kHandEyeHeader) + "\n1,2,3,1,0,0,0,10,20,30,1,0,0,0\n1,2,3,1.1,0,0,0,10,20,30,1,0,0,0\n",
                  "handeye.csv"));
  ASSERT_FALSE(h);
  EXPECT_THAT(h.error().message, HasSubstr("handeye.csv: line 3"));
  EXPECT_THAT(h.error().message, HasSubstr("'em_qw'..'em_qz'"));
}

}  // namespace
}  // namespace hybridtrack::io
