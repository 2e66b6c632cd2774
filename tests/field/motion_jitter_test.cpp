#include "hybridtrack/field/motion_jitter.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <random>

#include "hybridtrack/field/jitter_law_fit.hpp"

namespace hybridtrack::field {
namespace {

/// A sensor sweeping smoothly at 144 Hz (about 100 mm/s, turning 30 deg/s) from 200 to 400 mm
/// range, with white noise of per-axis sigma(r) = 0.3 (r / 300)^4 mm and 0.05 deg per axis.
struct Sweep {
  std::vector<double> t;
  std::vector<Pose> T;
};

Sweep sweep(std::uint64_t seed, double duration_s, double tail_dof = 0.0) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal;
  std::student_t_distribution<double> student(tail_dof > 0.0 ? tail_dof : 1.0);
  const auto draw = [&] {
    if (tail_dof <= 0.0) return normal(rng);
    return student(rng) * std::sqrt((tail_dof - 2.0) / tail_dof);  // unit variance
  };
  Sweep s;
  for (double t = 0.0; t < duration_s; t += 1.0 / 144.0) {
    const double r = 300.0 + 100.0 * std::sin(2.0 * std::numbers::pi * t / 20.0);
    const Eigen::Vector3d p(r * std::cos(0.3 * t), r * std::sin(0.3 * t), 50.0 * std::sin(1.3 * t));
    const double sigma = 0.3 * std::pow(p.norm() / 300.0, 4.0);
    const Eigen::Vector3d noise(draw(), draw(), draw());
    const double rot_sigma = 0.05 * std::numbers::pi / 180.0;
    const Eigen::Vector3d rot_noise = rot_sigma * Eigen::Vector3d(draw(), draw(), draw());
    const Eigen::Quaterniond q = Eigen::Quaterniond(Eigen::AngleAxisd(0.5 * t, Eigen::Vector3d(0, 0.6, 0.8))) *
                                 Eigen::Quaterniond(Eigen::AngleAxisd(rot_noise.norm(), rot_noise.normalized()));
    s.t.push_back(t);
    s.T.push_back(*Pose::from_quaternion(q.normalized(), p + sigma * noise));
  }
  return s;
}

TEST(MotionJitter, RecoversTheJitterLawOfASmoothlyMovingSensor) {
  const Sweep s = sweep(7, 60.0);
  const MotionJitterWindows w = motion_jitter_windows(s.t, s.T);
  ASSERT_GE(w.sd_mm.size(), 55u);
  auto fit = fit_em_jitter_law(w.range_mm, w.sd_mm, w.rotation_sd_deg);
  ASSERT_TRUE(fit);
  ASSERT_TRUE(fit->usable());
  EXPECT_TRUE(fit->exponent_fitted);
  EXPECT_NEAR(fit->law.exponent, 4.0, 0.25);
  const double at_300 = fit->law.sigma_ref_mm * std::pow(300.0 / fit->law.range_ref_mm, fit->law.exponent);
  EXPECT_NEAR(at_300, 0.3, 0.03);
  // Orientation: 0.05 deg per axis at every range, an RMS angle of 0.087 deg.
  std::vector<double> rot = w.rotation_sd_deg;
  std::sort(rot.begin(), rot.end());
  EXPECT_NEAR(rot[rot.size() / 2], 0.05 * std::sqrt(3.0), 0.01);
}

TEST(MotionJitter, HeavyTailsDoNotInflateTheCore) {
  // Unit-variance Student-t with 3 degrees of freedom: its core is narrower than its sd.
  const Sweep s = sweep(8, 30.0, 3.0);
  const MotionJitterWindows w = motion_jitter_windows(s.t, s.T);
  ASSERT_GE(w.sd_mm.size(), 25u);
  auto fit = fit_em_jitter_law(w.range_mm, w.sd_mm, w.rotation_sd_deg);
  ASSERT_TRUE(fit && fit->usable());
  const double at_300 = fit->law.sigma_ref_mm * std::pow(300.0 / fit->law.range_ref_mm, fit->law.exponent);
  EXPECT_LT(at_300, 0.3);
  EXPECT_GT(at_300, 0.12);
}

TEST(MotionJitter, GapsAndBadReadingsAreSkippedAndFewReadingsGiveNoWindows) {
  Sweep s = sweep(9, 10.0);
  // A 0.5 s dropout and a repeated time.
  s.t.erase(s.t.begin() + 300, s.t.begin() + 372);
  s.T.erase(s.T.begin() + 300, s.T.begin() + 372);
  s.t[700] = s.t[699];
  const MotionJitterWindows w = motion_jitter_windows(s.t, s.T);
  ASSERT_GE(w.sd_mm.size(), 8u);
  for (const double sd : w.sd_mm) {
    EXPECT_TRUE(std::isfinite(sd));
    EXPECT_LT(sd, 1.5);
  }
  const std::vector<double> t(s.t.begin(), s.t.begin() + 20);
  const std::vector<Pose> T(s.T.begin(), s.T.begin() + 20);
  EXPECT_TRUE(motion_jitter_windows(t, T).sd_mm.empty());
}

}  // namespace
}  // namespace hybridtrack::field
