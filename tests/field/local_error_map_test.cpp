// LocalErrorMap: the calibration's held-out error by place. Known answers on small layouts,
// the fall-backs where samples are few, lookups outside the box, and input that is refused.
#include "hybridtrack/field/local_error_map.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <vector>

#include "hybridtrack/field/calibrate.hpp"
#include "synthetic_fields.hpp"

namespace hybridtrack::field {
namespace {

using ::testing::HasSubstr;

/// A 5 x 5 x 5 lattice 25 mm apart from the origin (EM frame, mm): 100 mm along each axis.
std::vector<Eigen::Vector3d> lattice() {
  std::vector<Eigen::Vector3d> p;
  for (int k = 0; k < 5; ++k)
    for (int j = 0; j < 5; ++j)
      for (int i = 0; i < 5; ++i) p.emplace_back(25.0 * i, 25.0 * j, 25.0 * k);
  return p;
}

TEST(LocalErrorMap, EqualErrorsGiveThatValueEverywhere) {
  const std::vector<Eigen::Vector3d> p = lattice();
  auto map = build_local_error_map(p, std::vector<double>(p.size(), 0.7));
  ASSERT_TRUE(map) << map.error().message;
  // 100 mm / 50 mm cells: floor(2) + 1 = 3 cells per axis, from the lowest sample.
  EXPECT_EQ(map->cells, (std::array<int, 3>{3, 3, 3}));
  EXPECT_EQ(map->origin_em_mm, Eigen::Vector3d::Zero());
  ASSERT_EQ(map->error_mm.size(), 27u);
  for (const double e : map->error_mm) EXPECT_EQ(e, 0.7);
  EXPECT_EQ(map->global_mm, 0.7);
  EXPECT_EQ(map->at(Eigen::Vector3d(60.0, 10.0, 90.0)), 0.7);
}

TEST(LocalErrorMap, ACornerOfLargeErrorsIsLargerThereAndNotFarAway) {
  // Close steel at the corner (0, 0, 0): its samples' held-out errors are 3 mm, the rest 0.4.
  const std::vector<Eigen::Vector3d> p = lattice();
  std::vector<double> e(p.size(), 0.4);
  for (std::size_t i = 0; i < p.size(); ++i)
    if (p[i].norm() <= 40.0) e[i] = 3.0;
  auto map = build_local_error_map(p, e);
  ASSERT_TRUE(map) << map.error().message;
  // Within 50 mm of the corner cell's centre (25, 25, 25): 30 samples, 7 of them at 3 mm
  // (more than 5 %): the p95 is 3 mm.
  EXPECT_EQ(map->at(Eigen::Vector3d(10.0, 10.0, 10.0)), 3.0);
  // The far corner cell (centre 125, 125, 125) sees only samples at 0.4 mm.
  EXPECT_EQ(map->at(Eigen::Vector3d(100.0, 100.0, 100.0)), 0.4);
  EXPECT_EQ(map->max_mm(), 3.0);
  EXPECT_EQ(map->min_mm(), 0.4);
  // Globally 7 of 125 (5.6 %) are 3 mm: the global p95 is 3 mm too, so one figure would
  // carry the corner's error everywhere.
  EXPECT_EQ(map->global_mm, 3.0);
}

TEST(LocalErrorMap, FewSamplesNearACellTakeTheGlobalFigureOrTheLargestNearby) {
  // Two clusters 400 mm apart: the cells between them have no sample within 100 mm.
  std::vector<Eigen::Vector3d> p;
  std::vector<double> e;
  for (int i = 0; i < 10; ++i) {
    p.emplace_back(i, 0.0, 0.0);
    e.push_back(0.2);
    p.emplace_back(400.0 + i, 0.0, 0.0);
    e.push_back(i == 0 ? 5.0 : 1.0);
  }
  LocalErrorMapOptions o;
  o.min_samples = 8;
  auto map = build_local_error_map(p, e, o);
  ASSERT_TRUE(map) << map.error().message;
  EXPECT_EQ(map->cells[0], 9);  // 409 mm / 50 + 1
  // Global p95 of 20 errors (rank 19): 1.0 (one 5.0 among them).
  EXPECT_EQ(map->global_mm, 1.0);
  EXPECT_EQ(map->at(Eigen::Vector3d(200.0, 0.0, 0.0)), 1.0) << "nothing within 100 mm: the global figure";
  EXPECT_EQ(map->at(Eigen::Vector3d(5.0, 0.0, 0.0)), 0.2);
  EXPECT_EQ(map->at(Eigen::Vector3d(405.0, 0.0, 0.0)), 5.0) << "p95 of the ten there";
  // A cell with 10 samples within twice the radius but none within the radius: centre x = 325,
  // samples 400-409 are 75-84 mm away.
  EXPECT_EQ(map->at(Eigen::Vector3d(320.0, 0.0, 0.0)), 5.0);
}

TEST(LocalErrorMap, LookupsOutsideTheBoxTakeTheNearestCellAndAnEmptyMapIsNaN) {
  const std::vector<Eigen::Vector3d> p = lattice();
  std::vector<double> e(p.size(), 0.5);
  e.back() = 9.0;  // at (100, 100, 100): makes its cell's p95 large
  auto map = build_local_error_map(p, e);
  ASSERT_TRUE(map) << map.error().message;
  EXPECT_EQ(map->at(Eigen::Vector3d(500.0, 500.0, 500.0)), map->at(Eigen::Vector3d(100.0, 100.0, 100.0)));
  EXPECT_EQ(map->at(Eigen::Vector3d(-500.0, -500.0, -500.0)), map->at(Eigen::Vector3d::Zero()));
  EXPECT_TRUE(std::isfinite(map->at(Eigen::Vector3d::Constant(std::nan("")))));
  EXPECT_TRUE(std::isnan(LocalErrorMap{}.at(Eigen::Vector3d::Zero())));
  EXPECT_TRUE(std::isnan(LocalErrorMap{}.max_mm()));
  EXPECT_TRUE(std::isnan(LocalErrorMap{}.min_mm()));
}

TEST(LocalErrorMap, BadInputIsRefusedNamingTheValue) {
  const std::vector<Eigen::Vector3d> p = lattice();
  EXPECT_THAT(build_local_error_map(p, std::vector<double>(3, 0.5)).error().message,
              HasSubstr("125 positions and 3 held-out errors"));
  std::vector<double> e(p.size(), 0.5);
  e[7] = -1.0;
  EXPECT_THAT(build_local_error_map(p, e).error().message, HasSubstr("sample 7"));
  LocalErrorMapOptions o;
  o.cell_mm = 0.0;
  EXPECT_THAT(build_local_error_map(p, std::vector<double>(p.size(), 0.5), o).error().message, HasSubstr("cell 0 mm"));
  o = {};
  o.cell_mm = 0.1;  // 1001 cells along each axis
  EXPECT_THAT(build_local_error_map(p, std::vector<double>(p.size(), 0.5), o).error().message,
              HasSubstr("more than 200 cells"));

  LocalErrorMap bad;
  bad.cell_mm = 50.0;
  bad.cells = {2, 2, 2};
  bad.error_mm = {0.1, 0.2};
  EXPECT_THAT(validate(bad).error().message, HasSubstr("2 values for 2 x 2 x 2 cells"));
}

TEST(LocalErrorMap, CalibrateMapsWhereTheModelCannotFollowTheField) {
  // A smooth wave everywhere plus a sharp dent near one corner (a steel clamp 30 mm away):
  // the polynomial follows the wave but not the dent, so the held-out errors, and the map,
  // are larger at the dent than across the volume.
  const Eigen::Vector3d dent(0.0, 0.0, -250.0);
  const auto field = [&](const Eigen::Vector3d& p) -> Eigen::Vector3d {
    const Eigen::Vector3d d = p - dent;
    return Eigen::Vector3d(2.0 * std::sin(p.y() / 90.0), 1.0, std::cos(p.x() / 110.0)) +
           Eigen::Vector3d(6.0, -4.0, 3.0) * std::exp(-d.squaredNorm() / (2.0 * 25.0 * 25.0));
  };
  io::CalibrationPairs pairs;
  for (int k = 0; k < 9; ++k)
    for (int j = 0; j < 9; ++j)
      for (int i = 0; i < 9; ++i) {
        const Eigen::Vector3d p_em = Eigen::Vector3d(-100.0, -100.0, -300.0) + 25.0 * Eigen::Vector3d(i, j, k);
        pairs.p_em.push_back(p_em);
        pairs.p_opt.push_back(testing::kT_opt_em * (p_em + field(p_em)));
        pairs.line.push_back(pairs.line.size() + 2);
      }
  CalibrateOptions options;
  options.degree = 4;
  auto result = calibrate(pairs, options);
  ASSERT_TRUE(result) << result.error().message;
  ASSERT_TRUE(result->usable()) << result->degeneracy();
  const LocalErrorMap& map = result->calibration.local_error;
  ASSERT_FALSE(map.empty());
  const double at_dent = map.at(dent);
  std::vector<double> cells = map.error_mm;
  std::nth_element(cells.begin(), cells.begin() + static_cast<std::ptrdiff_t>(cells.size() / 2), cells.end());
  const double median = cells[cells.size() / 2];
  EXPECT_GT(at_dent, 3.0 * median) << "dent " << at_dent << " mm, median cell " << median << " mm";
  EXPECT_EQ(at_dent, map.max_mm()) << "no cell is worse than the dent's";
  EXPECT_EQ(map.global_mm, result->calibration.fit.cv_p95_mm) << "the same held-out errors";
}

}  // namespace
}  // namespace hybridtrack::field
