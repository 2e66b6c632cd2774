#include "hybridtrack/field/calibrate.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstddef>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "hybridtrack/core/pose.hpp"
#include "hybridtrack/field/em_corrector.hpp"
#include "synthetic_fields.hpp"

namespace hybridtrack::field {
namespace {

using testing::exp_so3;
using testing::kT_opt_em;
using testing::orientation_distortion;

using testing::dipole_field;
using testing::Field;
using testing::kLow;

/// A gentler distortion than the dipole (sinusoidal, up to about 4 mm), whose residuals after
/// the rigid registration stay well inside the robust cut-off.
Eigen::Vector3d wave_field(const Eigen::Vector3d& p_em) {
  const double w = 2.0 * M_PI / 400.0;
  return Eigen::Vector3d(3.0 * std::sin(w * p_em.y() + 0.2), -2.0 * std::cos(w * p_em.z()),
                         1.5 + std::sin(w * (p_em.x() + p_em.z())));
}

/// One pair: the EM tracker reports `p_em` (and R_em_sensor), the sensor truly is at
/// p_em + Delta(p_em) with Delta the dipole field, the optical tracker sees it at eq. 1
/// P_opt = R p_true + T, with the true orientation R q_true.
void add_pair(io::CalibrationPairs& pairs, const Eigen::Vector3d& p_em, const Eigen::Quaterniond& q_true_em,
              bool with_orientation, const Field& field = dipole_field) {
  pairs.p_em.push_back(p_em);
  pairs.p_opt.push_back(kT_opt_em * (p_em + field(p_em)));
  if (with_orientation) {
    pairs.q_em.push_back(exp_so3(-orientation_distortion(p_em)) * q_true_em);
    pairs.q_opt.push_back(kT_opt_em.rotation() * q_true_em);
  }
  pairs.line.push_back(pairs.line.size() + 2);
}

/// The paper's grid over the test volume of synthetic_fields.hpp: 5 x 5 x 5 EM readings
/// 50 mm apart (i fastest), with random sensor orientations.
io::CalibrationPairs grid_pairs(bool with_orientation = true, const Field& field = dipole_field) {
  std::mt19937_64 rng(4242);
  std::uniform_real_distribution<double> angle(-2.0, 2.0);
  io::CalibrationPairs pairs;
  for (int k = 0; k < 5; ++k)
    for (int j = 0; j < 5; ++j)
      for (int i = 0; i < 5; ++i) {
        const Eigen::Vector3d p_em = kLow + 50.0 * Eigen::Vector3d(i, j, k);
        add_pair(pairs, p_em, exp_so3(Eigen::Vector3d(angle(rng), angle(rng), angle(rng))), with_orientation, field);
      }
  return pairs;
}

double rotation_error_deg(const Pose& a, const Pose& b) {
  return a.rotation().angularDistance(b.rotation()) * 180.0 / M_PI;
}

/// Largest distance between where `a` and `b` put the grid's EM points (mm).
double registration_difference_mm(const Pose& a, const Pose& b, const io::CalibrationPairs& pairs) {
  double worst = 0.0;
  for (const Eigen::Vector3d& p : pairs.p_em) worst = std::max(worst, (a * p - b * p).norm());
  return worst;
}

/// Held-out readings strictly inside the grid, off its nodes, through `EmCorrector` (eq. 3):
/// the largest distance (mm) of a corrected position from the true optical position.
double held_out_error_mm(const Calibration& cal) {
  const EmCorrector corrector(cal);
  double worst = 0.0;
  for (const Eigen::Vector3d& p_em : {Eigen::Vector3d(12.0, -37.0, -160.0), Eigen::Vector3d(-63.0, 71.0, -222.0),
                                      Eigen::Vector3d(88.0, 5.0, -75.0), Eigen::Vector3d(-20.0, -80.0, -110.0)}) {
    const CorrectedReading r = corrector.correct(p_em);
    EXPECT_EQ(r.status, TrackingStatus::Ok) << p_em.transpose();
    EXPECT_TRUE(r.position_corrected) << p_em.transpose();
    worst = std::max(worst, (r.p_opt_mm - kT_opt_em * (p_em + dipole_field(p_em))).norm());
  }
  return worst;
}

/// Uncorrected (eq. 1 alone under the true registration), the held-out readings are off by the field.
TEST(CalibrateTest, HeldOutReadingsAreDistortedByMillimetresWithoutCorrection) {
  double worst = 0.0;
  for (const Eigen::Vector3d& p_em : {Eigen::Vector3d(12.0, -37.0, -160.0), Eigen::Vector3d(-63.0, 71.0, -222.0),
                                      Eigen::Vector3d(88.0, 5.0, -75.0), Eigen::Vector3d(-20.0, -80.0, -110.0)}) {
    worst = std::max(worst, dipole_field(p_em).norm());
  }
  EXPECT_GT(worst, 1.0);  // so the tolerances below are a real correction
}

TEST(CalibrateTest, TrilinearRecoversTheRegistrationAndCorrectsHeldOutReadings) {
  const io::CalibrationPairs pairs = grid_pairs();
  CalibrateOptions options;
  options.method = "trilinear";
  auto result = calibrate(pairs, options);
  ASSERT_TRUE(result) << result.error().message;
  ASSERT_TRUE(result->usable()) << result->degeneracy();
  EXPECT_TRUE(result->registration_usable);
  EXPECT_EQ(result->degeneracy(), "");
  const Calibration& cal = result->calibration;
  // The registration absorbs the mean of the few-mm field, nothing more.
  EXPECT_LT(rotation_error_deg(cal.T_opt_em, kT_opt_em), 0.2);
  EXPECT_LT(registration_difference_mm(cal.T_opt_em, kT_opt_em, pairs), 3.0);
  EXPECT_EQ(cal.registration.method, "svd");
  EXPECT_EQ(cal.registration.pairs, 125u);
  EXPECT_TRUE(cal.registration.rejected.empty());
  ASSERT_NE(cal.model, nullptr);
  EXPECT_EQ(cal.method(), "trilinear");
  EXPECT_TRUE(cal.model->corrects_orientation());
  EXPECT_EQ(cal.fit.samples, 125u);
  EXPECT_EQ(cal.fit.folds, 5);
  EXPECT_EQ(cal.fit.cv_block_mm, 50.0);
  // The lattice reproduces its nodes exactly (eq. 2 per node).
  EXPECT_LT(cal.fit.residual_max_mm, 1e-9);
  EXPECT_EQ(cal.volume_margin_mm, 5.0);
  EXPECT_EQ(cal.out_of_volume, OutOfVolumePolicy::PassUncorrected);
  // Left for the caller.
  EXPECT_EQ(cal.em_device, "unknown");
  EXPECT_EQ(cal.created_utc, "");
  EXPECT_EQ(cal.source, "");
  EXPECT_LT(held_out_error_mm(cal), 0.05);
}

TEST(CalibrateTest, PolynomialRecoversTheRegistrationAndCorrectsHeldOutReadings) {
  const io::CalibrationPairs pairs = grid_pairs();
  CalibrateOptions options;
  // Degree 4 by hand: on the bare 125-node grid the degree chosen by the blocked
  // cross-validation (6, 84 basis functions) oscillates between the nodes by about 1 mm.
  options.degree = 4;
  options.volume_margin_mm = 2.0;
  options.out_of_volume = OutOfVolumePolicy::Drop;
  auto result = calibrate(pairs, options);
  ASSERT_TRUE(result) << result.error().message;
  ASSERT_TRUE(result->usable()) << result->degeneracy();
  const Calibration& cal = result->calibration;
  EXPECT_LT(rotation_error_deg(cal.T_opt_em, kT_opt_em), 0.2);
  EXPECT_LT(registration_difference_mm(cal.T_opt_em, kT_opt_em, pairs), 3.0);
  EXPECT_EQ(cal.method(), "poly");
  EXPECT_EQ(cal.fit.parameters.rfind("degree 4,", 0), 0u) << cal.fit.parameters;
  EXPECT_TRUE(cal.model->corrects_orientation());
  EXPECT_EQ(cal.volume_margin_mm, 2.0);
  EXPECT_EQ(cal.out_of_volume, OutOfVolumePolicy::Drop);
  EXPECT_LT(held_out_error_mm(cal), 0.2);
}

TEST(CalibrateTest, DistortionFreePairsGiveTheRegistrationExactly) {
  io::CalibrationPairs pairs = grid_pairs(false);
  for (std::size_t i = 0; i < pairs.size(); ++i) pairs.p_opt[i] = kT_opt_em * pairs.p_em[i];
  auto result = calibrate(pairs, {});
  ASSERT_TRUE(result) << result.error().message;
  ASSERT_TRUE(result->usable()) << result->degeneracy();
  EXPECT_LT(registration_difference_mm(result->calibration.T_opt_em, kT_opt_em, pairs), 1e-9);
  EXPECT_LT(result->calibration.registration.fre_max_mm, 1e-9);
  EXPECT_LT(result->calibration.fit.cv_max_mm, 1e-9);
}

TEST(CalibrateTest, UnknownMethodIsAnInvalidArgumentNamingIt) {
  CalibrateOptions options;
  options.method = "spline";
  auto result = calibrate(grid_pairs(), options);
  ASSERT_FALSE(result);
  EXPECT_EQ(result.error().code, ErrorCode::InvalidArgument);
  EXPECT_NE(result.error().message.find("'spline'"), std::string::npos) << result.error().message;

  const FieldFitter fitter = make_field_fitter(options, false);
  ASSERT_TRUE(fitter);
  FieldSamples samples;
  samples.p_measured_em = grid_pairs(false).p_em;
  samples.p_reference_em = samples.p_measured_em;
  auto model = fitter(samples);
  ASSERT_FALSE(model);
  EXPECT_EQ(model.error().code, ErrorCode::InvalidArgument);
  EXPECT_NE(model.error().message.find("'spline'"), std::string::npos) << model.error().message;
}

TEST(CalibrateTest, CollinearPairsAreRefusedByTheRegistration) {
  io::CalibrationPairs pairs;
  for (int i = 0; i < 20; ++i) {
    add_pair(pairs, Eigen::Vector3d(10.0 * i, 5.0 * i, -250.0 + 2.0 * i), Eigen::Quaterniond::Identity(), true);
  }
  for (const bool robust : {false, true}) {
    CalibrateOptions options;
    options.robust = robust;
    auto result = calibrate(pairs, options);
    ASSERT_FALSE(result) << robust;
    EXPECT_EQ(result.error().code, ErrorCode::Degenerate) << robust;
    EXPECT_EQ(result.error().message.rfind("registration: ", 0), 0u) << result.error().message;
    EXPECT_NE(result.error().message.find("collinear"), std::string::npos) << result.error().message;
  }
}

TEST(CalibrateTest, NotUsableResultsSayWhyInTheCommandsWords) {
  auto usable = calibrate(grid_pairs(), {});
  ASSERT_TRUE(usable) << usable.error().message;
  ASSERT_TRUE(usable->usable());

  CalibrationResult robust;
  robust.calibration.registration.method = "svd-robust";
  robust.calibration.registration.pairs = 125;
  robust.calibration.registration.rejected.assign(70, 0);
  EXPECT_FALSE(robust.usable());
  EXPECT_EQ(robust.degeneracy(), "the robust registration is not usable (70 of 125 pairs rejected)");

  CalibrationResult plain;
  plain.calibration.registration.method = "svd";
  EXPECT_FALSE(plain.usable());
  EXPECT_EQ(plain.degeneracy(), "the registration is not usable (degenerate point layout)");

  CalibrationResult fit = *usable;
  fit.calibration.fit.cv_rms_mm = std::numeric_limits<double>::quiet_NaN();
  EXPECT_TRUE(fit.registration_usable);
  EXPECT_FALSE(fit.usable());
  EXPECT_EQ(fit.degeneracy(), "the fit report is not usable (non-finite figures)");
}

TEST(CalibrateTest, WithoutOrientationTheModelCorrectsPositionsOnly) {
  const io::CalibrationPairs pairs = grid_pairs();
  for (const std::string method : {"trilinear", "poly"}) {
    CalibrateOptions options;
    options.method = method;
    options.orientation = false;
    auto result = calibrate(pairs, options);
    ASSERT_TRUE(result) << result.error().message;
    ASSERT_TRUE(result->usable()) << result->degeneracy();
    const Calibration& cal = result->calibration;
    EXPECT_FALSE(cal.model->corrects_orientation()) << method;
    EXPECT_EQ(cal.model->rotation_correction(Eigen::Vector3d(12.0, -37.0, -160.0)), Eigen::Vector3d::Zero());
    EXPECT_TRUE(std::isnan(cal.fit.rotation_residual_rms_deg)) << method;
    EXPECT_TRUE(std::isnan(cal.fit.rotation_cv_rms_deg)) << method;
    // A reading with an orientation keeps its measured one, only registered (eq. 1).
    const EmCorrector corrector(cal);
    const Eigen::Quaterniond q_em = exp_so3(Eigen::Vector3d(0.3, 0.2, -0.1));
    const CorrectedReading r = corrector.correct(Eigen::Vector3d(12.0, -37.0, -160.0), &q_em);
    EXPECT_TRUE(r.position_corrected);
    EXPECT_TRUE(r.has_orientation);
    EXPECT_FALSE(r.orientation_corrected);
    EXPECT_LT(r.q_opt_sensor.angularDistance(cal.T_opt_em.rotation() * q_em), 1e-12);
  }
  // The same pairs with orientation on do correct it, to within a fraction of a degree.
  auto with = calibrate(pairs, {});
  ASSERT_TRUE(with) << with.error().message;
  EXPECT_TRUE(with->calibration.model->corrects_orientation());
  EXPECT_LT(with->calibration.fit.rotation_cv_rms_deg, 0.5);
}

TEST(CalibrateTest, RobustRegistrationRejectsAGrossOutlierAndFitsAsWithoutIt) {
  // The wave field: the dipole's strong bottom layer would be (rightly) cut as well.
  constexpr std::size_t kOutlier = 37;
  io::CalibrationPairs corrupted = grid_pairs(true, wave_field);
  corrupted.p_opt[kOutlier] += Eigen::Vector3d(40.0, -30.0, 20.0);
  io::CalibrationPairs clean = grid_pairs(true, wave_field);
  for (auto* v : {&clean.p_em, &clean.p_opt}) v->erase(v->begin() + kOutlier);
  for (auto* v : {&clean.q_em, &clean.q_opt}) v->erase(v->begin() + kOutlier);
  clean.line.erase(clean.line.begin() + kOutlier);

  CalibrateOptions options;
  options.robust = true;
  auto robust = calibrate(corrupted, options);
  ASSERT_TRUE(robust) << robust.error().message;
  ASSERT_TRUE(robust->usable()) << robust->degeneracy();
  const Calibration& r = robust->calibration;
  EXPECT_EQ(r.registration.method, "svd-robust");
  EXPECT_EQ(r.registration.pairs, 125u);
  EXPECT_EQ(r.registration.rejected, std::vector<std::size_t>{kOutlier});
  EXPECT_EQ(r.fit.samples, 124u);

  options.robust = false;
  auto reference = calibrate(clean, options);
  ASSERT_TRUE(reference) << reference.error().message;
  const Calibration& c = reference->calibration;
  EXPECT_LT(registration_difference_mm(r.T_opt_em, c.T_opt_em, clean), 1e-9);
  EXPECT_NEAR(r.registration.fre_rms_mm, c.registration.fre_rms_mm, 1e-9);
  EXPECT_NEAR(r.registration.fre_max_mm, c.registration.fre_max_mm, 1e-9);
  EXPECT_EQ(r.fit.parameters, c.fit.parameters);
  EXPECT_NEAR(r.fit.cv_rms_mm, c.fit.cv_rms_mm, 1e-9);
  for (const Eigen::Vector3d& p : {Eigen::Vector3d(12.0, -37.0, -160.0), Eigen::Vector3d(-63.0, 71.0, -222.0)}) {
    EXPECT_LT((r.model->position_offset(p) - c.model->position_offset(p)).norm(), 1e-9) << p.transpose();
  }

  // Without --robust the outlier pulls the registration and stays in the fit.
  auto plain = calibrate(corrupted, options);
  ASSERT_TRUE(plain) << plain.error().message;
  EXPECT_TRUE(plain->calibration.registration.rejected.empty());
  EXPECT_GT(registration_difference_mm(plain->calibration.T_opt_em, c.T_opt_em, clean), 0.1);
}

TEST(CalibrateTest, FitAndCrossValidationFailuresNameTheirStage) {
  const io::CalibrationPairs pairs = grid_pairs();
  CalibrateOptions options;
  options.method = "trilinear";
  options.grid_spacing_mm = 20.0;  // the readings do not sit on a 20 mm lattice
  auto fit = calibrate(pairs, options);
  ASSERT_FALSE(fit);
  EXPECT_EQ(fit.error().message.rfind("trilinear fit: ", 0), 0u) << fit.error().message;

  options = {};
  options.cv_block_mm = 1000.0;  // one cube, fewer than 5 folds
  auto cv = calibrate(pairs, options);
  ASSERT_FALSE(cv);
  EXPECT_EQ(cv.error().message.rfind("cross-validation: ", 0), 0u) << cv.error().message;
}

TEST(CalibrateTest, InconsistentInputIsAnInvalidArgument) {
  io::CalibrationPairs pairs = grid_pairs();
  pairs.q_opt.pop_back();
  auto orientations = calibrate(pairs, {});
  ASSERT_FALSE(orientations);
  EXPECT_EQ(orientations.error().code, ErrorCode::InvalidArgument);

  CalibrateOptions options;
  options.volume_margin_mm = -1.0;
  auto margin = calibrate(grid_pairs(), options);
  ASSERT_FALSE(margin);
  EXPECT_EQ(margin.error().code, ErrorCode::InvalidArgument);
}

}  // namespace
}  // namespace hybridtrack::field
