#include "hybridtrack/field/cross_validation.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>
#include <numbers>
#include <random>

#include "hybridtrack/core/pose.hpp"
#include "synthetic_fields.hpp"
#include "hybridtrack/field/polynomial_model.hpp"
#include "hybridtrack/field/rbf_model.hpp"

namespace hybridtrack::field {
namespace {

using testing::dipole_field;
using testing::Field;
using testing::kHigh;
using testing::kLow;
using testing::make_samples;
using testing::random_point;

/// A rotation offset field (rad), up to a few degrees.
Eigen::Vector3d omega_field(const Eigen::Vector3d& p) {
  const double x = p.x() / 100.0;
  const double z = (p.z() + 150.0) / 100.0;
  return Eigen::Vector3d(0.03 + 0.02 * x * z, -0.04 * z * z, 0.05 * x);
}

/// Adds orientations with q_ref = exp(omega(p)) * q_meas, the reference noisy by `sigma_deg` per axis.
void add_orientations(std::mt19937_64& rng, FieldSamples& s, double sigma_deg) {
  std::uniform_real_distribution<double> angle(-3.0, 3.0);
  std::normal_distribution<double> noise(0.0, deg_to_rad(sigma_deg));
  for (const Eigen::Vector3d& p : s.p_measured_em) {
    const Eigen::Quaterniond q_true(Eigen::AngleAxisd(angle(rng), Eigen::Vector3d(1, -1, 2).normalized()));
    const Eigen::Vector3d w = omega_field(p);
    s.q_measured_em.push_back(Eigen::Quaterniond(Eigen::AngleAxisd(-w.norm(), w.normalized())) * q_true);
    const Eigen::Vector3d e(noise(rng), noise(rng), noise(rng));
    s.q_reference_em.push_back(corrected_orientation(e, q_true));
  }
}

FieldFitter polynomial_fitter(const PolynomialOptions& options = {}) {
  return [options](const FieldSamples& s) { return fit_polynomial(s, options); };
}

TEST(CvFoldAssignment, IsBalancedAndDeterministic) {
  const std::vector<int> a = cv_fold_assignment(103, 5, 7);
  const std::vector<int> b = cv_fold_assignment(103, 5, 7);
  const std::vector<int> c = cv_fold_assignment(103, 5, 8);
  ASSERT_EQ(a.size(), 103u);
  EXPECT_EQ(a, b);
  EXPECT_NE(a, c);
  for (int f = 0; f < 5; ++f) {
    const auto count = std::count(a.begin(), a.end(), f);
    EXPECT_TRUE(count == 20 || count == 21) << "fold " << f << " has " << count;
  }
  // Shuffled: not the plain round-robin i % 5.
  int in_order = 0;
  for (std::size_t i = 0; i < a.size(); ++i) in_order += a[i] == static_cast<int>(i % 5) ? 1 : 0;
  EXPECT_LT(in_order, 50);
}

TEST(RotationOffset, RoundTripsThroughTheCorrection) {
  std::mt19937_64 rng(301);
  std::normal_distribution<double> g(0.0, 1.0);
  for (int i = 0; i < 200; ++i) {
    const Eigen::Quaterniond q_meas = Eigen::Quaterniond(g(rng), g(rng), g(rng), g(rng)).normalized();
    const Eigen::Quaterniond q_ref = Eigen::Quaterniond(g(rng), g(rng), g(rng), g(rng)).normalized();
    const Eigen::Vector3d r = rotation_offset_rad(q_ref, q_meas);
    EXPECT_LE(r.norm(), std::numbers::pi + 1e-12);
    EXPECT_LT(corrected_orientation(r, q_meas).angularDistance(q_ref), 1e-9);
  }
  const Eigen::Quaterniond q(Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitY()));
  EXPECT_LT((rotation_offset_rad(q, Eigen::Quaterniond::Identity()) - Eigen::Vector3d(0, 0.3, 0)).norm(), 1e-12);
  EXPECT_LT(rotation_offset_rad(q, q).norm(), 1e-12);
}

TEST(VolumeCoverage, CountsOccupiedCells) {
  Volume v;
  v.min_mm = Eigen::Vector3d(0, 0, 0);
  v.max_mm = Eigen::Vector3d(50, 50, 50);
  EXPECT_DOUBLE_EQ(volume_coverage({}, v), 0.0);
  EXPECT_DOUBLE_EQ(volume_coverage({Eigen::Vector3d(1, 1, 1), Eigen::Vector3d(2, 2, 2)}, v), 1.0 / 125.0);
  EXPECT_DOUBLE_EQ(volume_coverage({Eigen::Vector3d(1, 1, 1), Eigen::Vector3d(50, 50, 50)}, v), 2.0 / 125.0);
  EXPECT_DOUBLE_EQ(volume_coverage({Eigen::Vector3d(60, 1, 1)}, v), 0.0);  // outside
  std::vector<Eigen::Vector3d> grid;
  for (int i = 0; i < 5; ++i) {
    for (int j = 0; j < 5; ++j) {
      for (int k = 0; k < 5; ++k) grid.emplace_back(5.0 + 10.0 * i, 5.0 + 10.0 * j, 5.0 + 10.0 * k);
    }
  }
  EXPECT_DOUBLE_EQ(volume_coverage(grid, v), 1.0);
  grid.resize(25);  // the i = 0 slab only
  EXPECT_DOUBLE_EQ(volume_coverage(grid, v), 0.2);
}

TEST(CrossValidate, ReportNumbersAreSaneOnNoisyData) {
  const double sigma = 0.25;  // mm per axis
  std::mt19937_64 rng(302);
  const FieldSamples samples = make_samples(rng, 600, dipole_field, sigma);
  auto report = cross_validate(samples, 5, 11, polynomial_fitter(PolynomialOptions{.degree = 3}));
  ASSERT_TRUE(report) << report.error().message;
  EXPECT_TRUE(report->usable());
  EXPECT_EQ(report->method, "poly");
  EXPECT_EQ(report->samples, 600u);
  EXPECT_EQ(report->folds, 5);
  EXPECT_EQ(report->parameters, "degree 3, lambda 1e-06, 20 basis functions");
  EXPECT_GE(report->cv_rms_mm, report->residual_rms_mm);
  EXPECT_GE(report->cv_max_mm, report->cv_p95_mm);
  EXPECT_GE(report->cv_p95_mm, report->cv_rms_mm);  // for a chi-like error distribution
  EXPECT_GE(report->residual_max_mm, report->residual_rms_mm);
  // Noise level of a 3-D error: sigma * sqrt(3).
  EXPECT_NEAR(report->cv_rms_mm, sigma * std::sqrt(3.0), 0.1 * sigma * std::sqrt(3.0));
  EXPECT_TRUE(std::isnan(report->rotation_residual_rms_deg));
  EXPECT_TRUE(std::isnan(report->rotation_cv_rms_deg));
  // 600 uniform samples leave a cell of the 125 empty with probability exp(-4.8) each.
  EXPECT_GE(report->coverage, 0.97);
  EXPECT_LE(report->coverage, 1.0);
}

TEST(CrossValidate, OverfittingShowsAsAGapBetweenTrainingAndHeldOutError) {
  std::mt19937_64 rng(303);
  const FieldSamples samples = make_samples(rng, 150, dipole_field, 0.5);
  auto low = cross_validate(samples, 5, 3, polynomial_fitter(PolynomialOptions{.degree = 1}));
  auto high = cross_validate(samples, 5, 3, polynomial_fitter(PolynomialOptions{.degree = 5}));  // 56 of 120
  ASSERT_TRUE(low && high);
  EXPECT_LT(high->residual_rms_mm, low->residual_rms_mm);
  EXPECT_GT(high->cv_rms_mm, 1.2 * high->residual_rms_mm);
  EXPECT_GT(high->cv_rms_mm - high->residual_rms_mm, low->cv_rms_mm - low->residual_rms_mm);
}

TEST(CrossValidate, SameSeedSameNumbersOtherSeedOtherFolds) {
  std::mt19937_64 rng(304);
  const FieldSamples samples = make_samples(rng, 200, dipole_field, 0.3);
  const FieldFitter fit = polynomial_fitter(PolynomialOptions{.degree = 2});
  auto a = cross_validate(samples, 4, 99, fit);
  auto b = cross_validate(samples, 4, 99, fit);
  auto c = cross_validate(samples, 4, 100, fit);
  ASSERT_TRUE(a && b && c);
  EXPECT_EQ(a->cv_rms_mm, b->cv_rms_mm);
  EXPECT_EQ(a->cv_max_mm, b->cv_max_mm);
  EXPECT_EQ(a->cv_p95_mm, b->cv_p95_mm);
  EXPECT_NE(a->cv_rms_mm, c->cv_rms_mm);
  EXPECT_EQ(a->residual_rms_mm, c->residual_rms_mm);  // the full fit does not depend on the folds
}

TEST(CrossValidate, SmoothNonPolynomialFieldIsFittedToTheNoiseLevelByBothModels) {
  const double sigma = 0.2;  // mm per axis
  std::mt19937_64 rng(305);
  const FieldSamples samples = make_samples(rng, 2000, dipole_field, sigma);
  struct Case {
    std::string method;
    FieldFitter fit;
    double truth_rms_limit_mm;
  };
  const Case cases[] = {
      {"poly", polynomial_fitter(), 0.1},
      {"rbf", [](const FieldSamples& s) { return fit_rbf(s); }, 0.1},
  };
  for (const Case& c : cases) {
    auto report = cross_validate(samples, 5, 1, c.fit);
    ASSERT_TRUE(report) << report.error().message;
    EXPECT_TRUE(report->usable());
    EXPECT_EQ(report->method, c.method);
    EXPECT_NEAR(report->cv_rms_mm, sigma * std::sqrt(3.0), 0.08 * sigma * std::sqrt(3.0))
        << c.method << " " << report->parameters;
    EXPECT_GE(report->cv_rms_mm, report->residual_rms_mm) << c.method;
    // Against the true field on fresh points: well below the noise (0.35 mm 3-D RMS).
    auto model = c.fit(samples);
    ASSERT_TRUE(model);
    double sum = 0.0;
    for (int i = 0; i < 500; ++i) {
      const Eigen::Vector3d p = random_point(rng);
      sum += ((*model)->position_offset(p) - dipole_field(p)).squaredNorm();
    }
    EXPECT_LT(std::sqrt(sum / 500.0), c.truth_rms_limit_mm) << c.method << " " << report->parameters;
  }
}

TEST(CrossValidate, ReportsRotationErrorsWithOrientations) {
  std::mt19937_64 rng(306);
  FieldSamples samples = make_samples(rng, 400, dipole_field, 0.2);
  add_orientations(rng, samples, 0.1);
  auto report = cross_validate(samples, 5, 2, polynomial_fitter(PolynomialOptions{.degree = 3}));
  ASSERT_TRUE(report) << report.error().message;
  EXPECT_TRUE(report->usable());
  // The reference noise of 0.1 deg per axis gives a 3-D angle RMS of 0.1 * sqrt(3) deg.
  EXPECT_NEAR(report->rotation_cv_rms_deg, 0.1 * std::sqrt(3.0), 0.02);
  EXPECT_GE(report->rotation_cv_rms_deg, report->rotation_residual_rms_deg);
  // Uncorrected, the orientation error is the size of omega: several degrees.
  double uncorrected = 0.0;
  for (std::size_t i = 0; i < samples.size(); ++i) {
    uncorrected += std::pow(rad_to_deg(samples.q_measured_em[i].angularDistance(samples.q_reference_em[i])), 2);
  }
  EXPECT_GT(std::sqrt(uncorrected / 400.0), 10.0 * report->rotation_cv_rms_deg);
}

TEST(CrossValidate, CoverageOfACornerOnly) {
  std::mt19937_64 rng(307);
  FieldSamples samples = make_samples(rng, 300, dipole_field, 0.0);
  samples.p_measured_em.push_back(kLow);
  samples.p_reference_em.push_back(kLow + dipole_field(kLow));
  samples.p_measured_em.push_back(kHigh);
  samples.p_reference_em.push_back(kHigh + dipole_field(kHigh));
  // Move every random sample into the lowest x slab of the volume.
  for (std::size_t i = 0; i < 300; ++i) {
    Eigen::Vector3d& p = samples.p_measured_em[i];
    p.x() = kLow.x() + 0.1 * (p.x() - kLow.x());
    samples.p_reference_em[i] = p + dipole_field(p);
  }
  auto report = cross_validate(samples, 5, 1, polynomial_fitter(PolynomialOptions{.degree = 2}));
  ASSERT_TRUE(report) << report.error().message;
  EXPECT_NEAR(report->coverage, 26.0 / 125.0, 1e-12);  // the x slab plus the kHigh corner
}

TEST(CrossValidate, BadArgumentsAreErrorsNamingTheValue) {
  std::mt19937_64 rng(308);
  const FieldSamples samples = make_samples(rng, 30, dipole_field, 0.0);
  auto r = cross_validate(samples, 1, 1, polynomial_fitter());
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("got 1 folds for 30 samples"), std::string::npos) << r.error().message;
  r = cross_validate(samples, 31, 1, polynomial_fitter());
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("got 31 folds for 30 samples"), std::string::npos) << r.error().message;
  r = cross_validate(samples, 5, 1, FieldFitter{});
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("no fit function"), std::string::npos);
  r = cross_validate(FieldSamples{}, 5, 1, polynomial_fitter());
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("no calibration samples"), std::string::npos);
}

TEST(CrossValidate, AFailingFitNamesTheFold) {
  std::mt19937_64 rng(309);
  const FieldSamples samples = make_samples(rng, 30, dipole_field, 0.0);
  // Degree 3 needs 20 samples; training folds hold 15.
  auto r = cross_validate(samples, 2, 1, polynomial_fitter(PolynomialOptions{.degree = 3}));
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("cross-validation fold 1 of 2 (15 training samples)"), std::string::npos)
      << r.error().message;
  EXPECT_NE(r.error().message.find("20 basis functions but only 15 samples"), std::string::npos) << r.error().message;
}

TEST(CheckSamples, RejectsBadQuaternionsNamingTheSample) {
  std::mt19937_64 rng(310);
  FieldSamples samples = make_samples(rng, 10, dipole_field, 0.0);
  add_orientations(rng, samples, 0.0);
  EXPECT_TRUE(check_samples(samples));
  samples.q_reference_em[6].coeffs() *= 1.1;
  Result<void> r = check_samples(samples);
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("reference orientation 6 is not a unit quaternion"), std::string::npos)
      << r.error().message;
  samples.q_reference_em.pop_back();
  samples.q_measured_em.pop_back();
  r = check_samples(samples);
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("9 orientations for 10 positions"), std::string::npos) << r.error().message;
}

TEST(FitReport, NotUsableWithoutCrossValidation) {
  FitReport report;
  EXPECT_FALSE(report.usable());
  report.samples = 10;
  report.folds = 5;
  report.residual_rms_mm = report.residual_max_mm = 0.1;
  report.cv_rms_mm = report.cv_max_mm = report.cv_p95_mm = 0.2;
  report.coverage = 0.5;
  EXPECT_TRUE(report.usable());
  report.rotation_cv_rms_deg = 0.3;  // one rotation figure without the other
  EXPECT_FALSE(report.usable());
  report.rotation_residual_rms_deg = 0.2;
  EXPECT_TRUE(report.usable());
  report.cv_max_mm = std::numeric_limits<double>::infinity();
  EXPECT_FALSE(report.usable());
}

}  // namespace
}  // namespace hybridtrack::field
