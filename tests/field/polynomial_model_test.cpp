#include "hybridtrack/field/polynomial_model.hpp"

#include <gtest/gtest.h>

#include "synthetic_fields.hpp"

#include <cmath>
#include <functional>
#include <limits>
#include <random>

namespace hybridtrack::field {
namespace {

using testing::Field;
using testing::make_samples;
using testing::random_point;

/// A cubic distortion in mm coordinates (not centred on the volume, so every Chebyshev
/// coefficient is exercised), a few mm in size.
Eigen::Vector3d cubic_field(const Eigen::Vector3d& p) {
  const double x = p.x() / 100.0;
  const double y = p.y() / 100.0;
  const double z = (p.z() + 120.0) / 100.0;
  return Eigen::Vector3d(1.5 + 0.8 * x - 0.6 * y * z + 0.9 * x * x * x - 0.4 * x * y * z,
                         -0.7 + 1.1 * y * y - 0.5 * x * z * z + 0.3 * z,
                         2.0 - 1.2 * z * z * z + 0.6 * x * y + 0.2 * y * y * z);
}

double max_error(const FieldModel& model, const Field& field, std::mt19937_64& rng, int queries) {
  double worst = 0.0;
  for (int i = 0; i < queries; ++i) {
    const Eigen::Vector3d p = random_point(rng);
    worst = std::max(worst, (model.position_offset(p) - field(p)).norm());
  }
  return worst;
}

TEST(PolynomialModel, BasisCountIsTheTetrahedralNumber) {
  EXPECT_EQ(polynomial_basis_count(0), 1u);
  EXPECT_EQ(polynomial_basis_count(1), 4u);
  EXPECT_EQ(polynomial_basis_count(3), 20u);
  EXPECT_EQ(polynomial_basis_count(6), 84u);
  EXPECT_EQ(polynomial_basis_count(kMaxPolynomialDegree), 286u);
}

TEST(PolynomialModel, RecoversACubicFieldWithDegreeThreeAndAbove) {
  std::mt19937_64 rng(101);
  const FieldSamples samples = make_samples(rng, 500, cubic_field, 0.0);
  for (const int degree : {3, 4, 5}) {
    PolynomialOptions options;
    options.degree = degree;
    options.lambda = 1e-12;
    auto model = PolynomialModel::fit(samples, options);
    ASSERT_TRUE(model) << model.error().message;
    EXPECT_EQ((*model)->degree(), degree);
    EXPECT_EQ((*model)->basis_size(), polynomial_basis_count(degree));
    EXPECT_FALSE((*model)->corrects_orientation());
    EXPECT_EQ((*model)->rotation_correction(Eigen::Vector3d(0, 0, -100)), Eigen::Vector3d::Zero());
    EXPECT_LT(max_error(**model, cubic_field, rng, 300), 1e-6) << "degree " << degree;
  }
}

TEST(PolynomialModel, DefaultRidgeBiasIsFarBelowTrackerNoise) {
  std::mt19937_64 rng(102);
  const FieldSamples samples = make_samples(rng, 500, cubic_field, 0.0);
  auto model = PolynomialModel::fit(samples, PolynomialOptions{.degree = 3});
  ASSERT_TRUE(model) << model.error().message;
  const double error = max_error(**model, cubic_field, rng, 300);
  EXPECT_LT(error, 1e-3);
  EXPECT_GT(error, 1e-9);  // the ridge is really applied
}

TEST(PolynomialModel, DegreeTwoCannotRepresentTheCubicField) {
  std::mt19937_64 rng(103);
  const FieldSamples samples = make_samples(rng, 500, cubic_field, 0.0);
  auto model = PolynomialModel::fit(samples, PolynomialOptions{.degree = 2});
  ASSERT_TRUE(model) << model.error().message;
  EXPECT_GT(max_error(**model, cubic_field, rng, 300), 0.05);
}

TEST(PolynomialModel, VolumeIsTheBoundingBoxOfTheMeasuredPositions) {
  std::mt19937_64 rng(104);
  const FieldSamples samples = make_samples(rng, 100, cubic_field, 0.0);
  auto model = PolynomialModel::fit(samples, PolynomialOptions{.degree = 2});
  ASSERT_TRUE(model);
  Eigen::Vector3d lo = samples.p_measured_em[0];
  Eigen::Vector3d hi = samples.p_measured_em[0];
  for (const Eigen::Vector3d& p : samples.p_measured_em) {
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  EXPECT_EQ((*model)->volume().min_mm, lo);
  EXPECT_EQ((*model)->volume().max_mm, hi);
}

TEST(PolynomialModel, CrossValidationPicksAtLeastDegreeThreeForTheCubicField) {
  std::mt19937_64 rng(105);
  const FieldSamples samples = make_samples(rng, 500, cubic_field, 0.0);
  auto model = PolynomialModel::fit(samples);  // degree -1: chosen by CV over 1..6
  ASSERT_TRUE(model) << model.error().message;
  EXPECT_GE((*model)->degree(), 3);
  ASSERT_EQ((*model)->degree_cv_rms_mm().size(), 6u);
  EXPECT_GT((*model)->degree_cv_rms_mm()[1], 100.0 * (*model)->degree_cv_rms_mm()[2]);  // degree 2 vs 3
  EXPECT_NE((*model)->parameters().find("degree " + std::to_string((*model)->degree()) + " (by 5-fold CV)"),
            std::string::npos)
      << (*model)->parameters();
  EXPECT_LT(max_error(**model, cubic_field, rng, 300), 1e-3);
}

TEST(PolynomialModel, CrossValidationDoesNotPickTheMaximumForNoisyLowDegreeData) {
  const Field linear = [](const Eigen::Vector3d& p) {
    return Eigen::Vector3d(2.0 + 0.01 * p.x(), -1.0 + 0.02 * p.z(), 0.5 - 0.015 * p.y());
  };
  for (const std::uint64_t seed : {106u, 107u, 108u}) {
    std::mt19937_64 rng(seed);
    const FieldSamples samples = make_samples(rng, 500, linear, 0.5);
    auto model = PolynomialModel::fit(samples, PolynomialOptions{.max_degree = 6});
    ASSERT_TRUE(model) << model.error().message;
    EXPECT_LE((*model)->degree(), 2) << "seed " << seed;
    EXPECT_LT((*model)->degree(), 6);
  }
}

TEST(PolynomialModel, DegreeSelectionSkipsDegreesTooLargeForATrainingFold) {
  std::mt19937_64 rng(109);
  const FieldSamples samples = make_samples(rng, 40, cubic_field, 0.0);  // training folds of 32
  auto model = PolynomialModel::fit(samples, PolynomialOptions{.max_degree = 6});
  ASSERT_TRUE(model) << model.error().message;
  EXPECT_EQ((*model)->degree_cv_rms_mm().size(), 3u);  // degree 4 has 35 basis functions > 32
  EXPECT_LE((*model)->degree(), 3);
}

TEST(PolynomialModel, CorrectsAnOrientationField) {
  std::mt19937_64 rng(110);
  // Rotation offset (rad) as a quadratic field of the position, up to ~5 degrees.
  const auto omega = [](const Eigen::Vector3d& p) {
    const double x = p.x() / 100.0;
    const double z = (p.z() + 150.0) / 100.0;
    return Eigen::Vector3d(0.03 + 0.02 * x * z, -0.04 * z * z, 0.05 * x - 0.01 * p.y() / 100.0);
  };
  FieldSamples samples = make_samples(rng, 300, cubic_field, 0.0);
  std::uniform_real_distribution<double> angle(-3.0, 3.0);
  for (const Eigen::Vector3d& p : samples.p_measured_em) {
    const Eigen::Quaterniond q_true = Eigen::AngleAxisd(angle(rng), Eigen::Vector3d::UnitX()) *
                                      Eigen::AngleAxisd(angle(rng), Eigen::Vector3d::UnitY());
    const Eigen::Vector3d w = omega(p);
    // q_ref = exp(omega) * q_meas, i.e. q_meas = exp(-omega) * q_ref.
    samples.q_reference_em.push_back(q_true);
    samples.q_measured_em.push_back(Eigen::Quaterniond(Eigen::AngleAxisd(-w.norm(), w.normalized())) * q_true);
  }
  auto model = PolynomialModel::fit(samples, PolynomialOptions{.degree = 3, .lambda = 1e-12});
  ASSERT_TRUE(model) << model.error().message;
  EXPECT_TRUE((*model)->corrects_orientation());
  for (int i = 0; i < 100; ++i) {
    const Eigen::Vector3d p = random_point(rng);
    EXPECT_LT(((*model)->rotation_correction(p) - omega(p)).norm(), 1e-8);
    EXPECT_LT(((*model)->position_offset(p) - cubic_field(p)).norm(), 1e-6);
  }
  for (std::size_t i = 0; i < samples.size(); i += 37) {
    const Eigen::Quaterniond q =
        corrected_orientation((*model)->rotation_correction(samples.p_measured_em[i]), samples.q_measured_em[i]);
    EXPECT_LT(q.angularDistance(samples.q_reference_em[i]), 1e-8);
  }
}

TEST(PolynomialModel, FewerSamplesThanBasisFunctionsIsAnErrorNamingBoth) {
  std::mt19937_64 rng(111);
  const FieldSamples samples = make_samples(rng, 20, cubic_field, 0.0);
  auto r = PolynomialModel::fit(samples, PolynomialOptions{.degree = 4});
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, ErrorCode::InvalidArgument);
  EXPECT_NE(r.error().message.find("35 basis functions"), std::string::npos) << r.error().message;
  EXPECT_NE(r.error().message.find("20 samples"), std::string::npos) << r.error().message;
  EXPECT_TRUE(PolynomialModel::fit(samples, PolynomialOptions{.degree = 3}));  // 20 basis functions
}

TEST(PolynomialModel, TooFewSamplesForDegreeSelectionIsAnError) {
  std::mt19937_64 rng(112);
  const FieldSamples samples = make_samples(rng, 6, cubic_field, 0.0);
  auto r = PolynomialModel::fit(samples, PolynomialOptions{.folds = 2});  // training folds of 3 samples
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("leave only 3"), std::string::npos) << r.error().message;
}

TEST(PolynomialModel, NonFiniteInputIsAnErrorNamingTheSample) {
  std::mt19937_64 rng(113);
  FieldSamples samples = make_samples(rng, 50, cubic_field, 0.0);
  samples.p_measured_em[17].y() = std::numeric_limits<double>::quiet_NaN();
  auto r = fit_polynomial(samples, PolynomialOptions{.degree = 2});
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, ErrorCode::InvalidArgument);
  EXPECT_NE(r.error().message.find("measured position 17"), std::string::npos) << r.error().message;
}

TEST(PolynomialModel, SizeMismatchIsAnErrorNamingBothSizes) {
  std::mt19937_64 rng(114);
  FieldSamples samples = make_samples(rng, 50, cubic_field, 0.0);
  samples.p_reference_em.pop_back();
  auto r = fit_polynomial(samples, PolynomialOptions{.degree = 2});
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("50 measured positions but 49 reference positions"), std::string::npos)
      << r.error().message;
}

TEST(PolynomialModel, BadOptionsAreErrorsNamingTheValue) {
  std::mt19937_64 rng(115);
  const FieldSamples samples = make_samples(rng, 100, cubic_field, 0.0);
  const std::pair<PolynomialOptions, std::string> cases[] = {
      {PolynomialOptions{.degree = 11}, "degree 11"},
      {PolynomialOptions{.degree = -2}, "degree -2"},
      {PolynomialOptions{.degree = -1, .max_degree = 0}, "max_degree 0"},
      {PolynomialOptions{.degree = -1, .max_degree = 12}, "max_degree 12"},
      {PolynomialOptions{.degree = 2, .lambda = -1.0}, "lambda -1"},
      {PolynomialOptions{.degree = 2, .lambda = std::numeric_limits<double>::quiet_NaN()}, "lambda nan"},
      {PolynomialOptions{.degree = -1, .folds = 1}, "folds >= 2, got 1"},
  };
  for (const auto& [options, expected] : cases) {
    auto r = fit_polynomial(samples, options);
    ASSERT_FALSE(r) << expected;
    EXPECT_EQ(r.error().code, ErrorCode::InvalidArgument);
    EXPECT_NE(r.error().message.find(expected), std::string::npos) << r.error().message;
  }
}

TEST(PolynomialModel, FlatSamplesAreDegenerate) {
  std::mt19937_64 rng(116);
  FieldSamples samples = make_samples(rng, 100, cubic_field, 0.0);
  for (Eigen::Vector3d& p : samples.p_measured_em) p.z() = -120.0;
  auto r = fit_polynomial(samples, PolynomialOptions{.degree = 2});
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, ErrorCode::Degenerate);
  EXPECT_NE(r.error().message.find("span 0 mm along axis 2"), std::string::npos) << r.error().message;
}

TEST(PolynomialModel, SingularNormalEquationsWithoutRidgeAreDegenerate) {
  // Samples on the plane x + y = 0 make T_1(x) and T_1(y) dependent (up to the box mapping).
  std::mt19937_64 rng(117);
  FieldSamples samples = make_samples(rng, 100, cubic_field, 0.0);
  for (Eigen::Vector3d& p : samples.p_measured_em) p.y() = -p.x();
  auto r = fit_polynomial(samples, PolynomialOptions{.degree = 2, .lambda = 0.0});
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, ErrorCode::Degenerate);
  EXPECT_NE(r.error().message.find("singular"), std::string::npos) << r.error().message;
  EXPECT_TRUE(fit_polynomial(samples, PolynomialOptions{.degree = 2, .lambda = 1e-6}));  // the ridge resolves it
}

}  // namespace
}  // namespace hybridtrack::field
