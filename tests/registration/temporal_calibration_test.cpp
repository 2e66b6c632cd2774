// Temporal calibration by speed cross-correlation: known offsets on synthetic motion,
// occlusion gaps, too little motion, and bad input.
#include "hybridtrack/registration/temporal_calibration.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <random>
#include <vector>

namespace hybridtrack::registration {
namespace {

/// A hand-like path (mm): sums of incommensurate sines, so the speed has no short period.
Eigen::Vector3d path(double t) {
  const double w = 2.0 * std::numbers::pi;
  return {60.0 * std::sin(w * 0.31 * t) + 20.0 * std::sin(w * 0.71 * t + 1.0), 40.0 * std::sin(w * 0.47 * t + 0.3),
          -300.0 + 15.0 * std::sin(w * 0.93 * t + 2.0)};
}

struct Series {
  std::vector<double> t;
  std::vector<Eigen::Vector3d> p;
};

/// The path sampled at `rate_hz` for `duration_s`, stamped `delay_s` late, with per-axis
/// Gaussian noise; samples in [gap_from, gap_to) (true time) are left out.
Series sample(double rate_hz, double duration_s, double delay_s, double noise_mm, std::uint64_t seed,
              double gap_from = 0.0, double gap_to = 0.0, double still = 1.0) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> n(0.0, noise_mm);
  Series s;
  for (double t = 0.0; t < duration_s; t += 1.0 / rate_hz) {
    if (t >= gap_from && t < gap_to) continue;
    s.t.push_back(t + delay_s);
    s.p.push_back(still * path(t) + Eigen::Vector3d(n(rng), n(rng), n(rng)));
  }
  return s;
}

TEST(TemporalCalibration, RecoversTheLatencyDifferenceOfTwoTrackers) {
  // Optical at 50 Hz stamped 20 ms late, EM at 144 Hz stamped 10 ms late: the EM stamps are
  // 10 ms early against the optical ones, so moving(t - 0.010) = reference(t).
  const Series optical = sample(50.0, 30.0, 0.020, 0.1, 1);
  const Series em = sample(144.0, 30.0, 0.010, 0.35, 2);
  auto r = estimate_time_offset(optical.t, optical.p, em.t, em.p);
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_TRUE(r->usable()) << r->degeneracy();
  EXPECT_NEAR(r->lag_s, -0.010, 0.001);
  EXPECT_GT(r->correlation, 0.95);
  EXPECT_FALSE(r->at_search_edge);
}

TEST(TemporalCalibration, KnownOffsetsOfEitherSignAndOffGrid) {
  for (const double delay : {-0.137, -0.0033, 0.0, 0.0417, 0.25}) {
    const Series a = sample(60.0, 40.0, 0.0, 0.05, 3);
    const Series b = sample(100.0, 40.0, delay, 0.05, 4);
    auto r = estimate_time_offset(a.t, a.p, b.t, b.p);
    ASSERT_TRUE(r) << r.error().message;
    EXPECT_TRUE(r->usable()) << delay << ": " << r->degeneracy();
    EXPECT_NEAR(r->lag_s, delay, 0.0007) << delay;
  }
}

TEST(TemporalCalibration, OcclusionGapsAreNotBridged) {
  const Series optical = sample(50.0, 30.0, 0.020, 0.1, 5, 8.0, 12.0);  // 4 s without optical
  const Series em = sample(144.0, 30.0, 0.010, 0.35, 6);
  auto r = estimate_time_offset(optical.t, optical.p, em.t, em.p);
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_TRUE(r->usable()) << r->degeneracy();
  EXPECT_NEAR(r->lag_s, -0.010, 0.0015);
  EXPECT_LT(r->samples, static_cast<std::size_t>(26.0 / 0.002)) << "the gap's grid points are left out";
}

TEST(TemporalCalibration, AStillToolIsNotUsable) {
  const Series a = sample(50.0, 20.0, 0.0, 0.1, 7, 0.0, 0.0, 0.0);
  const Series b = sample(144.0, 20.0, 0.0, 0.35, 8, 0.0, 0.0, 0.0);
  auto r = estimate_time_offset(a.t, a.p, b.t, b.p);
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_FALSE(r->usable());
  EXPECT_NE(r->degeneracy().find("too little motion"), std::string::npos) << r->degeneracy();
}

TEST(TemporalCalibration, AnOffsetBeyondTheSearchRangeIsNotUsable) {
  const Series a = sample(60.0, 40.0, 0.0, 0.05, 9);
  const Series b = sample(60.0, 40.0, 0.8, 0.05, 10);
  TemporalCalibrationOptions o;
  o.max_lag_s = 0.3;
  auto r = estimate_time_offset(a.t, a.p, b.t, b.p, o);
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_FALSE(r->usable()) << r->lag_s;
}

TEST(TemporalCalibration, BadInputIsRefusedNamingIt) {
  const Series a = sample(50.0, 10.0, 0.0, 0.0, 11);
  Series b = a;
  b.p.pop_back();
  auto r = estimate_time_offset(a.t, a.p, b.t, b.p);
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("moving series has"), std::string::npos) << r.error().message;
  b = a;
  b.t[5] = b.t[4];
  r = estimate_time_offset(a.t, a.p, b.t, b.p);
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("sample 5 does not increase"), std::string::npos) << r.error().message;
  TemporalCalibrationOptions o;
  o.step_s = 0.0;
  r = estimate_time_offset(a.t, a.p, a.t, a.p, o);
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("step_s 0"), std::string::npos) << r.error().message;
  const Series shorter = sample(50.0, 1.5, 0.0, 0.0, 12);
  r = estimate_time_offset(a.t, a.p, shorter.t, shorter.p);
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("overlap"), std::string::npos) << r.error().message;
}

}  // namespace
}  // namespace hybridtrack::registration
