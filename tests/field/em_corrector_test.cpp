#include "hybridtrack/field/em_corrector.hpp"

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <limits>
#include <memory>
#include <random>
#include <vector>

#include "hybridtrack/core/pose.hpp"
#include "hybridtrack/field/cross_validation.hpp"
#include "hybridtrack/field/grid_lut.hpp"
#include "synthetic_fields.hpp"

namespace hybridtrack::field {
namespace {

using testing::exp_so3;
using testing::kT_opt_em;
using testing::orientation_distortion;

/// The lattice of the calibration grid in the EM frame: 5 x 5 x 5 nodes, 50 mm apart.
const Eigen::Vector3d kOrigin(-100.0, -100.0, -300.0);
constexpr double kSpacing = 50.0;

Eigen::Vector3d node_position(std::size_t i, std::size_t j, std::size_t k) {
  return kOrigin + kSpacing * Eigen::Vector3d(static_cast<double>(i), static_cast<double>(j), static_cast<double>(k));
}

/// What the EM tracker reports for a sensor truly at `p_true_em`: a smooth distortion of up
/// to about 4 mm.
Eigen::Vector3d distortion(const Eigen::Vector3d& p_true_em) {
  const double w = 2.0 * M_PI / 400.0;
  return Eigen::Vector3d(3.0 * std::sin(w * p_true_em.y() + 0.2), -2.0 * std::cos(w * p_true_em.z()),
                         1.5 + std::sin(w * (p_true_em.x() + p_true_em.z())));
}

/// The stylus placed on every node of the grid (i fastest): the EM tracker reports P_mag,
/// the optical tracker P_opt = R p_true + T; the sample's reference is R^T (P_opt - T).
struct GridRecording {
  std::vector<Eigen::Vector3d> P_mag;
  std::vector<Eigen::Vector3d> P_opt;
  FieldSamples samples;
};

GridRecording record_grid(bool with_orientation) {
  const Eigen::Matrix3d R = kT_opt_em.rotation_matrix();
  const Eigen::Vector3d& T = kT_opt_em.translation();
  std::mt19937_64 rng(9001);
  std::uniform_real_distribution<double> angle(-2.0, 2.0);
  GridRecording g;
  for (std::size_t k = 0; k < 5; ++k) {
    for (std::size_t j = 0; j < 5; ++j) {
      for (std::size_t i = 0; i < 5; ++i) {
        const Eigen::Vector3d p_true = node_position(i, j, k);
        const Eigen::Vector3d P_mag = p_true + distortion(p_true);
        const Eigen::Vector3d P_opt = R * p_true + T;
        g.P_mag.push_back(P_mag);
        g.P_opt.push_back(P_opt);
        g.samples.p_measured_em.push_back(P_mag);
        g.samples.p_reference_em.push_back(R.transpose() * (P_opt - T));
        if (with_orientation) {
          const Eigen::Quaterniond q_true = exp_so3(Eigen::Vector3d(angle(rng), angle(rng), angle(rng)));
          g.samples.q_reference_em.push_back(q_true);
          g.samples.q_measured_em.push_back(exp_so3(-orientation_distortion(P_mag)) * q_true);
        }
      }
    }
  }
  return g;
}

Calibration calibration_with(std::shared_ptr<const FieldModel> model, double margin_mm = 0.0,
                             OutOfVolumePolicy policy = OutOfVolumePolicy::PassUncorrected) {
  Calibration c;
  c.T_opt_em = kT_opt_em;
  c.model = std::move(model);
  c.volume_margin_mm = margin_mm;
  c.out_of_volume = policy;
  return c;
}

std::shared_ptr<const FieldModel> nearest_model(const GridRecording& g) {
  auto lut = fit_grid_lut(g.samples);
  if (!lut) {
    ADD_FAILURE() << lut.error().message;
    return nullptr;
  }
  return std::make_shared<NearestNodeModel>(lut->nearest());
}

// --- the paper's equations ---------------------------------------------------------------

TEST(EmCorrector, LookupTableHoldsEquationTwoTermByTerm) {
  const GridRecording g = record_grid(false);
  auto lut = fit_grid_lut(g.samples);
  ASSERT_TRUE(lut) << lut.error().message;
  ASSERT_EQ(lut->node_count(), 125u);
  const Eigen::Matrix3d R = kT_opt_em.rotation_matrix();
  const Eigen::Vector3d& T = kT_opt_em.translation();
  double largest = 0.0;
  for (std::size_t k = 0; k < 5; ++k) {
    for (std::size_t j = 0; j < 5; ++j) {
      for (std::size_t i = 0; i < 5; ++i) {
        const std::size_t n = i + 5 * (j + 5 * k);
        // eq. (2): Delta_ijk = R^T (P_opt - T) - P_mag.
        const Eigen::Vector3d delta = R.transpose() * (g.P_opt[n] - T) - g.P_mag[n];
        EXPECT_LT((lut->delta_em_mm()[lut->node_index(i, j, k)] - delta).norm(), 1e-12) << i << j << k;
        EXPECT_EQ(lut->p_mag_em_mm()[lut->node_index(i, j, k)], g.P_mag[n]);
        largest = std::max(largest, delta.norm());
      }
    }
  }
  EXPECT_GT(largest, 2.0);  // the distortion is not trivial
}

TEST(EmCorrector, ReadingsNearNodesFollowEquationThreeWithTheNearestNode) {
  const GridRecording g = record_grid(false);
  const auto model = nearest_model(g);
  ASSERT_NE(model, nullptr);
  // The margin covers the readings beyond the outer nodes.
  const EmCorrector corrector(calibration_with(model, 15.0));
  const Eigen::Matrix3d R = kT_opt_em.rotation_matrix();
  const Eigen::Vector3d& T = kT_opt_em.translation();
  std::mt19937_64 rng(9002);
  std::uniform_real_distribution<double> offset(-5.0, 5.0);
  for (std::size_t k = 0; k < 5; ++k) {
    for (std::size_t j = 0; j < 5; ++j) {
      for (std::size_t i = 0; i < 5; ++i) {
        const std::size_t n = i + 5 * (j + 5 * k);
        const Eigen::Vector3d delta = R.transpose() * (g.P_opt[n] - T) - g.P_mag[n];  // eq. (2)
        // At the node itself eq. (3) gives back the optical position.
        const CorrectedReading at_node = corrector.correct(g.P_mag[n]);
        ASSERT_EQ(at_node.status, TrackingStatus::Ok) << i << j << k;
        EXPECT_TRUE(at_node.has_position);
        EXPECT_TRUE(at_node.position_corrected);
        EXPECT_FALSE(at_node.has_orientation);
        EXPECT_LT((at_node.p_opt_mm - g.P_opt[n]).norm(), 1e-9) << i << j << k;
        // Near the node: P' = R (P_mag + Delta_nearest) + T.
        const Eigen::Vector3d p = g.P_mag[n] + Eigen::Vector3d(offset(rng), offset(rng), offset(rng));
        const CorrectedReading near = corrector.correct(p);
        ASSERT_EQ(near.status, TrackingStatus::Ok) << i << j << k;
        EXPECT_TRUE(near.position_corrected);
        EXPECT_LT((near.p_opt_mm - (R * (p + delta) + T)).norm(), 1e-9) << i << j << k;
      }
    }
  }
}

// --- out of volume and invalid input ------------------------------------------------------

class EmCorrectorVolume : public ::testing::Test {
 protected:
  void SetUp() override {
    model = nearest_model(record_grid(false));
    ASSERT_NE(model, nullptr);
    box = model->volume();
  }
  std::shared_ptr<const FieldModel> model;
  Volume box;
  static constexpr double kMargin = 10.0;
};

TEST_F(EmCorrectorVolume, ReadingBeyondTheMarginPassesRegisteredButUncorrected) {
  const EmCorrector corrector(calibration_with(model, kMargin, OutOfVolumePolicy::PassUncorrected));
  const Eigen::Quaterniond q_em = exp_so3(Eigen::Vector3d(0.3, 0.2, -0.1));
  for (const Eigen::Vector3d& p : {Eigen::Vector3d(box.max_mm.x() + kMargin + 0.5, box.min_mm.y() + 10.0, -200.0),
                                   Eigen::Vector3d(0.0, box.min_mm.y() - kMargin - 0.01, -200.0),
                                   Eigen::Vector3d(1e4, -1e4, 1e5)}) {
    EXPECT_FALSE(corrector.inside(p));
    const CorrectedReading r = corrector.correct(p, &q_em);
    EXPECT_EQ(r.status, TrackingStatus::OutOfVolume) << p.transpose();
    EXPECT_TRUE(r.has_position);
    EXPECT_FALSE(r.position_corrected);
    EXPECT_EQ(r.p_opt_mm, kT_opt_em * p) << p.transpose();  // eq. (1) only, exactly
    EXPECT_TRUE(r.has_orientation);
    EXPECT_FALSE(r.orientation_corrected);
    EXPECT_LT(r.q_opt_sensor.angularDistance(kT_opt_em.rotation() * q_em), 1e-12);
  }
}

TEST_F(EmCorrectorVolume, ReadingBeyondTheMarginIsDroppedUnderTheDropPolicy) {
  const EmCorrector corrector(calibration_with(model, kMargin, OutOfVolumePolicy::Drop));
  const Eigen::Quaterniond q_em = exp_so3(Eigen::Vector3d(0.3, 0.2, -0.1));
  const Eigen::Vector3d p(0.0, 0.0, box.max_mm.z() + kMargin + 1.0);
  const CorrectedReading r = corrector.correct(p, &q_em);
  EXPECT_EQ(r.status, TrackingStatus::OutOfVolume);
  EXPECT_FALSE(r.has_position);
  EXPECT_FALSE(r.position_corrected);
  EXPECT_FALSE(r.has_orientation);
  EXPECT_FALSE(r.orientation_corrected);
  // Inside, the same corrector still corrects.
  const CorrectedReading inside = corrector.correct(Eigen::Vector3d(0.0, 0.0, box.max_mm.z() - 1.0), &q_em);
  EXPECT_EQ(inside.status, TrackingStatus::Ok);
  EXPECT_TRUE(inside.has_position);
}

TEST_F(EmCorrectorVolume, ReadingWithinTheMarginIsCorrected) {
  const EmCorrector corrector(calibration_with(model, kMargin, OutOfVolumePolicy::Drop));
  for (const Eigen::Vector3d& p : {Eigen::Vector3d(box.max_mm.x() + kMargin - 0.5, 0.0, -200.0),
                                   Eigen::Vector3d(box.min_mm.x() - 3.0, box.min_mm.y() - 9.0, box.min_mm.z() - 1.0),
                                   Eigen::Vector3d(0.0, box.max_mm.y() + kMargin, -200.0) /* on the grown face */}) {
    EXPECT_FALSE(box.contains(p));
    EXPECT_TRUE(corrector.inside(p));
    const CorrectedReading r = corrector.correct(p);
    EXPECT_EQ(r.status, TrackingStatus::Ok) << p.transpose();
    EXPECT_TRUE(r.has_position);
    EXPECT_TRUE(r.position_corrected);
    const Eigen::Vector3d expected = kT_opt_em * (p + model->position_offset(p));
    EXPECT_LT((r.p_opt_mm - expected).norm(), 1e-9);
    EXPECT_GT((r.p_opt_mm - kT_opt_em * p).norm(), 0.3);  // the correction was applied
  }
}

TEST_F(EmCorrectorVolume, ACorrectedReadingCarriesTheLocalErrorWhereItIsAndNoOtherDoes) {
  Calibration cal = calibration_with(model, kMargin, OutOfVolumePolicy::PassUncorrected);
  EXPECT_TRUE(std::isnan(EmCorrector(cal).correct(box.min_mm).local_error_mm)) << "no map";
  cal.local_error.origin_em_mm = box.min_mm;
  cal.local_error.cell_mm = 1e4;  // one cell for x below min + 1e4 ...
  cal.local_error.cells = {2, 1, 1};
  cal.local_error.error_mm = {0.4, 1.7};
  cal.local_error.global_mm = 1.7;
  ASSERT_TRUE(validate(cal.local_error));
  const EmCorrector corrector(cal);
  const CorrectedReading r = corrector.correct(box.min_mm);
  ASSERT_EQ(r.status, TrackingStatus::Ok);
  EXPECT_EQ(r.local_error_mm, 0.4);
  const CorrectedReading out = corrector.correct(box.max_mm + Eigen::Vector3d::Constant(kMargin + 1.0));
  ASSERT_EQ(out.status, TrackingStatus::OutOfVolume);
  EXPECT_TRUE(std::isnan(out.local_error_mm)) << "not corrected: no local error of the correction";
}

TEST_F(EmCorrectorVolume, WithoutAMarginTheBoxItselfIsTheLimit) {
  const EmCorrector corrector(calibration_with(model, 0.0));
  EXPECT_TRUE(corrector.inside(box.max_mm));
  EXPECT_TRUE(corrector.inside(box.min_mm));
  const Eigen::Vector3d just_out = box.max_mm + Eigen::Vector3d(0.0, 0.0, 1e-6);
  EXPECT_FALSE(corrector.inside(just_out));
  EXPECT_EQ(corrector.correct(just_out).status, TrackingStatus::OutOfVolume);
  EXPECT_EQ(corrector.correct(box.max_mm).status, TrackingStatus::Ok);
}

TEST_F(EmCorrectorVolume, NonFiniteInputIsInvalidWithoutAPosition) {
  const EmCorrector corrector(calibration_with(model, kMargin));
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  const Eigen::Quaterniond q_ok = Eigen::Quaterniond::Identity();
  for (const Eigen::Vector3d& p : {Eigen::Vector3d(nan, 0.0, -200.0), Eigen::Vector3d(0.0, 0.0, inf),
                                   Eigen::Vector3d(-inf, nan, 0.0)}) {
    for (const Eigen::Quaterniond* q : {static_cast<const Eigen::Quaterniond*>(nullptr), &q_ok}) {
      const CorrectedReading r = corrector.correct(p, q);
      EXPECT_EQ(r.status, TrackingStatus::Invalid);
      EXPECT_FALSE(r.has_position);
      EXPECT_FALSE(r.has_orientation);
      EXPECT_FALSE(r.position_corrected);
      EXPECT_FALSE(r.orientation_corrected);
    }
  }
  // A finite position with a NaN orientation is invalid too.
  const Eigen::Quaterniond q_nan(nan, 0.0, 0.0, 1.0);
  const CorrectedReading r = corrector.correct(Eigen::Vector3d(0.0, 0.0, -200.0), &q_nan);
  EXPECT_EQ(r.status, TrackingStatus::Invalid);
  EXPECT_FALSE(r.has_position);
  EXPECT_FALSE(r.has_orientation);
}

// --- orientation --------------------------------------------------------------------------

TEST(EmCorrectorOrientation, ModelThatCorrectsOrientationAppliesExpOfR) {
  const GridRecording g = record_grid(true);
  auto lut = fit_grid_lut(g.samples);
  ASSERT_TRUE(lut) << lut.error().message;
  ASSERT_TRUE(lut->corrects_orientation());
  const auto model = std::make_shared<TrilinearModel>(lut->trilinear());
  const EmCorrector corrector(calibration_with(model));
  std::mt19937_64 rng(9003);
  std::uniform_real_distribution<double> angle(-2.0, 2.0);
  std::uniform_real_distribution<double> unit(0.05, 0.95);
  const Volume& v = model->volume();
  double smallest_change = std::numeric_limits<double>::infinity();
  for (int m = 0; m < 200; ++m) {
    const Eigen::Vector3d p = v.min_mm + (v.max_mm - v.min_mm).cwiseProduct(Eigen::Vector3d(unit(rng), unit(rng), unit(rng)));
    const Eigen::Quaterniond q_em = exp_so3(Eigen::Vector3d(angle(rng), angle(rng), angle(rng)));
    const CorrectedReading r = corrector.correct(p, &q_em);
    ASSERT_EQ(r.status, TrackingStatus::Ok);
    EXPECT_TRUE(r.has_orientation);
    EXPECT_TRUE(r.orientation_corrected);
    EXPECT_TRUE(r.position_corrected);
    // q_opt = R_opt_em * exp(r(p)) * q_em.
    const Eigen::Quaterniond expected =
        kT_opt_em.rotation() * corrected_orientation(model->rotation_correction(p), q_em);
    EXPECT_LT(r.q_opt_sensor.angularDistance(expected), 1e-12);
    EXPECT_LT(std::abs(r.q_opt_sensor.norm() - 1.0), 1e-12);
    smallest_change = std::min(smallest_change, r.q_opt_sensor.angularDistance(kT_opt_em.rotation() * q_em));
  }
  EXPECT_GT(smallest_change, deg_to_rad(0.5));  // the correction is never trivial here
}

TEST(EmCorrectorOrientation, ModelWithoutOrientationsOnlyRegistersTheOrientation) {
  const GridRecording g = record_grid(false);
  const auto model = nearest_model(g);
  ASSERT_NE(model, nullptr);
  ASSERT_FALSE(model->corrects_orientation());
  const EmCorrector corrector(calibration_with(model));
  const Eigen::Quaterniond q_em = exp_so3(Eigen::Vector3d(-0.7, 1.1, 0.25));
  const Eigen::Vector3d p = g.P_mag[62];
  const CorrectedReading r = corrector.correct(p, &q_em);
  ASSERT_EQ(r.status, TrackingStatus::Ok);
  EXPECT_TRUE(r.position_corrected);
  EXPECT_TRUE(r.has_orientation);
  EXPECT_FALSE(r.orientation_corrected);
  EXPECT_LT(r.q_opt_sensor.angularDistance(kT_opt_em.rotation() * q_em), 1e-12);
  EXPECT_LT((r.p_opt_mm - g.P_opt[62]).norm(), 1e-9);
}

TEST(EmCorrectorRegistrationOnly, ReadingsAreRegisteredNeverCorrected) {
  const EmCorrector corrector(calibration_with(nullptr, 10.0, OutOfVolumePolicy::Drop));
  const Eigen::Quaterniond q_em = exp_so3(Eigen::Vector3d(0.2, -0.4, 0.9));
  for (const Eigen::Vector3d& p : {Eigen::Vector3d(0.0, 0.0, -200.0), Eigen::Vector3d(5e3, -2e4, 1e5)}) {
    EXPECT_FALSE(corrector.inside(p));
    const CorrectedReading r = corrector.correct(p, &q_em);
    EXPECT_EQ(r.status, TrackingStatus::Ok) << p.transpose();
    EXPECT_TRUE(r.has_position);
    EXPECT_EQ(r.p_opt_mm, kT_opt_em * p);
    EXPECT_FALSE(r.position_corrected);
    EXPECT_TRUE(r.has_orientation);
    EXPECT_FALSE(r.orientation_corrected);
    EXPECT_LT(r.q_opt_sensor.angularDistance(kT_opt_em.rotation() * q_em), 1e-12);
    const CorrectedReading position_only = corrector.correct(p);
    EXPECT_EQ(position_only.status, TrackingStatus::Ok);
    EXPECT_FALSE(position_only.has_orientation);
    EXPECT_EQ(position_only.p_opt_mm, kT_opt_em * p);
  }
  EXPECT_EQ(corrector.correct(Eigen::Vector3d(0.0, std::nan(""), 0.0)).status, TrackingStatus::Invalid);
}

}  // namespace
}  // namespace hybridtrack::field
