#include "hybridtrack/field/rbf_model.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <limits>
#include <random>

#include "hybridtrack/core/pose.hpp"
#include "synthetic_fields.hpp"

namespace hybridtrack::field {
namespace {

using testing::dipole_field;
using testing::Field;
using testing::make_samples;
using testing::random_point;

TEST(RbfModel, InterpolatesExactlyAtTheCentresWithoutSmoothing) {
  std::mt19937_64 rng(201);
  const FieldSamples samples = make_samples(rng, 300, dipole_field, 0.3);  // noise too: it must be reproduced
  auto model = RbfModel::fit(samples, RbfOptions{.smoothing = 0.0});
  ASSERT_TRUE(model) << model.error().message;
  EXPECT_EQ((*model)->centres(), 300u);
  for (std::size_t i = 0; i < samples.size(); ++i) {
    const Eigen::Vector3d delta = samples.p_reference_em[i] - samples.p_measured_em[i];
    EXPECT_LT(((*model)->position_offset(samples.p_measured_em[i]) - delta).norm(), 1e-8) << "sample " << i;
  }
}

TEST(RbfModel, SmoothingStopsInterpolatingTheNoise) {
  std::mt19937_64 rng(202);
  const FieldSamples samples = make_samples(rng, 300, dipole_field, 0.3);
  auto model = RbfModel::fit(samples, RbfOptions{.smoothing = 1e-3});
  ASSERT_TRUE(model) << model.error().message;
  double sum = 0.0;
  for (std::size_t i = 0; i < samples.size(); ++i) {
    const Eigen::Vector3d delta = samples.p_reference_em[i] - samples.p_measured_em[i];
    sum += ((*model)->position_offset(samples.p_measured_em[i]) - delta).squaredNorm();
  }
  EXPECT_GT(std::sqrt(sum / 300.0), 0.05);
}

TEST(RbfModel, ReproducesALinearFieldEverywhereAtAnySmoothing) {
  const Field linear = [](const Eigen::Vector3d& p) {
    return Eigen::Vector3d(2.0 + 0.01 * p.x() - 0.003 * p.z(), -1.0 + 0.02 * p.z(), 0.5 - 0.015 * p.y());
  };
  std::mt19937_64 rng(203);
  const FieldSamples samples = make_samples(rng, 200, linear, 0.0);
  for (const double smoothing : {0.0, 1e-3, 1.0}) {
    auto model = RbfModel::fit(samples, RbfOptions{.smoothing = smoothing});
    ASSERT_TRUE(model) << model.error().message;
    for (int i = 0; i < 200; ++i) {
      // Inside the volume and up to 50 mm beyond it.
      const Eigen::Vector3d p = random_point(rng) * 1.25;
      EXPECT_LT(((*model)->position_offset(p) - linear(p)).norm(), 1e-8) << "smoothing " << smoothing;
    }
  }
}

TEST(RbfModel, ApproximatesASmoothFieldBetweenTheSamples) {
  std::mt19937_64 rng(204);
  const FieldSamples samples = make_samples(rng, 500, dipole_field, 0.0);
  auto model = RbfModel::fit(samples, RbfOptions{.smoothing = 0.0});
  ASSERT_TRUE(model) << model.error().message;
  double worst = 0.0;
  for (int i = 0; i < 300; ++i) {
    // Keep 10 mm away from the faces, where scattered samples leave gaps.
    const Eigen::Vector3d p = random_point(rng) * 0.9 + Eigen::Vector3d(0, 0, -15.0);
    worst = std::max(worst, ((*model)->position_offset(p) - dipole_field(p)).norm());
  }
  EXPECT_LT(worst, 0.1);  // of a field up to 5 mm
}

TEST(RbfModel, CorrectsAnOrientationField) {
  std::mt19937_64 rng(205);
  const auto omega = [](const Eigen::Vector3d& p) {
    const double x = p.x() / 100.0;
    const double z = (p.z() + 150.0) / 100.0;
    return Eigen::Vector3d(0.03 + 0.02 * x * z, -0.04 * z * z, 0.05 * std::sin(x));
  };
  FieldSamples samples = make_samples(rng, 400, dipole_field, 0.0);
  std::uniform_real_distribution<double> angle(-3.0, 3.0);
  for (const Eigen::Vector3d& p : samples.p_measured_em) {
    const Eigen::Quaterniond q_true(Eigen::AngleAxisd(angle(rng), Eigen::Vector3d(1, 2, 3).normalized()));
    const Eigen::Vector3d w = omega(p);
    samples.q_reference_em.push_back(q_true);
    samples.q_measured_em.push_back(Eigen::Quaterniond(Eigen::AngleAxisd(-w.norm(), w.normalized())) * q_true);
  }
  auto model = RbfModel::fit(samples, RbfOptions{.smoothing = 0.0});
  ASSERT_TRUE(model) << model.error().message;
  EXPECT_TRUE((*model)->corrects_orientation());
  for (std::size_t i = 0; i < samples.size(); i += 13) {
    const Eigen::Quaterniond q =
        corrected_orientation((*model)->rotation_correction(samples.p_measured_em[i]), samples.q_measured_em[i]);
    EXPECT_LT(q.angularDistance(samples.q_reference_em[i]), 1e-9);
  }
  for (int i = 0; i < 100; ++i) {
    const Eigen::Vector3d p = random_point(rng) * 0.9 + Eigen::Vector3d(0, 0, -15.0);
    EXPECT_LT(((*model)->rotation_correction(p) - omega(p)).norm(), deg_to_rad(0.02));
  }
}

TEST(RbfModel, WithoutOrientationsTheRotationCorrectionIsZero) {
  std::mt19937_64 rng(206);
  auto model = RbfModel::fit(make_samples(rng, 50, dipole_field, 0.0));
  ASSERT_TRUE(model);
  EXPECT_FALSE((*model)->corrects_orientation());
  EXPECT_EQ((*model)->rotation_correction(Eigen::Vector3d(0, 0, -100)), Eigen::Vector3d::Zero());
  EXPECT_EQ((*model)->method(), "rbf");
}

TEST(RbfModel, MoreSamplesThanMaxCentresAreSubsampledByStride) {
  std::mt19937_64 rng(207);
  const FieldSamples samples = make_samples(rng, 50, dipole_field, 0.0);
  auto model = RbfModel::fit(samples, RbfOptions{.smoothing = 0.0, .max_centres = 20});
  ASSERT_TRUE(model) << model.error().message;
  EXPECT_EQ((*model)->centres(), 20u);
  EXPECT_EQ((*model)->samples_given(), 50u);
  EXPECT_NE((*model)->parameters().find("20 centres of 50 samples"), std::string::npos) << (*model)->parameters();
  // Interpolates the strided subset (indices floor(k * 50 / 20)) exactly, and not the others.
  for (std::size_t k = 0; k < 20; ++k) {
    const std::size_t i = k * 50 / 20;
    const Eigen::Vector3d delta = samples.p_reference_em[i] - samples.p_measured_em[i];
    EXPECT_LT(((*model)->position_offset(samples.p_measured_em[i]) - delta).norm(), 1e-8) << "sample " << i;
  }
  const Eigen::Vector3d delta1 = samples.p_reference_em[1] - samples.p_measured_em[1];
  EXPECT_GT(((*model)->position_offset(samples.p_measured_em[1]) - delta1).norm(), 1e-6);
  // The volume still covers every sample.
  for (const Eigen::Vector3d& p : samples.p_measured_em) EXPECT_TRUE((*model)->volume().contains(p));
}

TEST(RbfModel, BadOptionsAreErrorsNamingTheValue) {
  std::mt19937_64 rng(208);
  const FieldSamples samples = make_samples(rng, 50, dipole_field, 0.0);
  const std::pair<RbfOptions, std::string> cases[] = {
      {RbfOptions{.smoothing = -0.5}, "smoothing -0.5"},
      {RbfOptions{.smoothing = std::numeric_limits<double>::infinity()}, "smoothing inf"},
      {RbfOptions{.smoothing = 0.0, .max_centres = 3}, "max_centres 3"},
  };
  for (const auto& [options, expected] : cases) {
    auto r = fit_rbf(samples, options);
    ASSERT_FALSE(r) << expected;
    EXPECT_EQ(r.error().code, ErrorCode::InvalidArgument);
    EXPECT_NE(r.error().message.find(expected), std::string::npos) << r.error().message;
  }
}

TEST(RbfModel, TooFewSamplesIsAnError) {
  std::mt19937_64 rng(209);
  auto r = fit_rbf(make_samples(rng, 3, dipole_field, 0.0));
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("at least 4 samples, got 3"), std::string::npos) << r.error().message;
}

TEST(RbfModel, InvalidSamplesAreErrors) {
  std::mt19937_64 rng(210);
  FieldSamples samples = make_samples(rng, 30, dipole_field, 0.0);
  samples.p_reference_em[4].x() = std::numeric_limits<double>::infinity();
  auto r = fit_rbf(samples);
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("reference position 4 is not finite"), std::string::npos) << r.error().message;
  samples = make_samples(rng, 30, dipole_field, 0.0);
  samples.q_measured_em.assign(30, Eigen::Quaterniond::Identity());
  samples.q_reference_em.assign(29, Eigen::Quaterniond::Identity());
  r = fit_rbf(samples);
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("30 measured orientations but 29 reference orientations"), std::string::npos)
      << r.error().message;
}

TEST(RbfModel, CoplanarSamplesAreDegenerate) {
  std::mt19937_64 rng(211);
  FieldSamples samples = make_samples(rng, 60, dipole_field, 0.0);
  for (Eigen::Vector3d& p : samples.p_measured_em) p.z() = -100.0 + 0.5 * p.x();  // a tilted plane
  auto r = fit_rbf(samples);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, ErrorCode::Degenerate);
  EXPECT_NE(r.error().message.find("coplanar"), std::string::npos) << r.error().message;
}

TEST(RbfModel, RepeatedPositionsNeedSmoothing) {
  std::mt19937_64 rng(212);
  FieldSamples samples = make_samples(rng, 60, dipole_field, 0.3);
  samples.p_measured_em.push_back(samples.p_measured_em[7]);
  samples.p_reference_em.push_back(samples.p_reference_em[7] + Eigen::Vector3d(0.5, 0, 0));
  auto r = fit_rbf(samples, RbfOptions{.smoothing = 0.0});
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, ErrorCode::Degenerate);
  EXPECT_NE(r.error().message.find("singular"), std::string::npos) << r.error().message;
  auto smoothed = fit_rbf(samples, RbfOptions{.smoothing = 1e-3});
  ASSERT_TRUE(smoothed) << smoothed.error().message;
  // The two readings at one position are averaged, near enough.
  const Eigen::Vector3d mean =
      0.5 * (samples.p_reference_em[7] + samples.p_reference_em.back()) - samples.p_measured_em[7];
  EXPECT_LT(((*smoothed)->position_offset(samples.p_measured_em[7]) - mean).norm(), 0.3);
}

}  // namespace
}  // namespace hybridtrack::field
