// Clock alignment of two devices that share no clock: known offsets of tens of seconds on
// synthetic hand-like motion seen by two trackers in different frames, with noise, with a
// constant-speed stretch, and the degenerate cases (no motion, constant speed, periodic
// motion, an offset beyond the searched range), and bad input.
#include "hybridtrack/registration/clock_alignment.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <array>
#include <cmath>
#include <functional>
#include <numbers>
#include <random>
#include <vector>

namespace hybridtrack::registration {
namespace {

using ::testing::HasSubstr;

/// A point moved by hand (mm, true time s): per axis a seeded sum of 8 sines of random
/// frequency (0.05-1.2 Hz), amplitude and phase, so the speed has no period.
class HandMotion {
 public:
  explicit HandMotion(std::uint64_t seed) {
    std::mt19937_64 rng(seed);
    std::uniform_real_distribution<double> f(0.05, 1.2), a(5.0, 30.0), ph(0.0, 2.0 * std::numbers::pi);
    for (auto& axis : terms_) {
      for (auto& term : axis) term = {f(rng), a(rng), ph(rng)};
    }
  }
  [[nodiscard]] Eigen::Vector3d operator()(double t) const {
    Eigen::Vector3d p(0.0, 0.0, -250.0);
    for (int k = 0; k < 3; ++k) {
      for (const auto& [freq, amp, phase] : terms_[static_cast<std::size_t>(k)]) {
        p(k) += amp * std::sin(2.0 * std::numbers::pi * freq * t + phase);
      }
    }
    return p;
  }

 private:
  struct Term {
    double freq, amp, phase;
  };
  std::array<std::array<Term, 8>, 3> terms_{};
};

struct ClockSeries {
  std::vector<double> t;
  std::vector<Eigen::Vector3d> p;
};

/// What a device saw: a file started at true time `start_s` for `duration_s`, a line every
/// 1/rate_hz, times in the device's clock (0 at the file's start), positions mapped into the
/// device's frame by T_device_world with per-axis Gaussian noise.
ClockSeries device_file(const std::function<Eigen::Vector3d(double)>& motion, double start_s, double duration_s,
                        double rate_hz, const Eigen::Isometry3d& T_device_world, double noise_mm, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> n(0.0, noise_mm);
  ClockSeries s;
  const auto lines = static_cast<std::size_t>(duration_s * rate_hz);
  for (std::size_t i = 0; i < lines; ++i) {
    const double t = static_cast<double>(i) / rate_hz;
    s.t.push_back(t);
    s.p.push_back(T_device_world * motion(start_s + t) + Eigen::Vector3d(n(rng), n(rng), n(rng)));
  }
  return s;
}

Eigen::Isometry3d polaris_frame() {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.rotate(Eigen::AngleAxisd(0.7, Eigen::Vector3d(1.0, 2.0, -0.5).normalized()));
  T.pretranslate(Eigen::Vector3d(120.0, -40.0, -1500.0));
  return T;
}

Result<ClockAlignmentReport> align(const ClockSeries& reference, const ClockSeries& moving,
                                   const ClockAlignmentOptions& options = {}) {
  return align_clocks(reference.t, reference.p, moving.t, moving.p, options);
}

TEST(ClockAlignment, RecoversTheOffsetOfTwoFilesStartedByHand) {
  // The Aurora file (reference, 40 lines/s) starts at true time 20 s, the Polaris file
  // (moving, 20 lines/s) 17.3 s earlier: moving(t + 17.3) = reference(t).
  const HandMotion motion(11);
  const ClockSeries aurora = device_file(motion, 20.0, 120.0, 40.0, Eigen::Isometry3d::Identity(), 0.3, 1);
  const ClockSeries polaris = device_file(motion, 2.7, 150.0, 20.0, polaris_frame(), 0.1, 2);
  auto r = align(aurora, polaris);
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_TRUE(r->usable()) << r->degeneracy();
  EXPECT_NEAR(r->offset_s, 17.3, 0.003);
  EXPECT_NEAR(r->coarse_offset_s, 17.3, 0.05);
  EXPECT_GT(r->correlation, 0.95);
  EXPECT_LT(r->second_peak_correlation, 0.9 * r->coarse_correlation);
  EXPECT_EQ(r->segments_used, 5u);
  EXPECT_GT(r->uncertainty_s, 0.0);
  EXPECT_LT(r->uncertainty_s, 0.003);
  EXPECT_LT(std::abs(r->offset_s - 17.3), 5.0 * r->uncertainty_s + 0.001);
  EXPECT_FALSE(r->at_search_edge);
  EXPECT_TRUE(r->refined);
}

TEST(ClockAlignment, OffsetsOfEitherSignOffTheCoarseGrid) {
  const HandMotion motion(12);
  for (const double offset : {-42.037, -0.61, 3.3333, 55.02}) {
    // Reference starts at true time 60 s; moving starts `offset` earlier.
    const ClockSeries reference = device_file(motion, 60.0, 90.0, 40.0, Eigen::Isometry3d::Identity(), 0.2, 3);
    const ClockSeries moving = device_file(motion, 60.0 - offset, 150.0, 20.0, polaris_frame(), 0.1, 4);
    auto r = align(reference, moving);
    ASSERT_TRUE(r) << offset << ": " << r.error().message;
    EXPECT_TRUE(r->usable()) << offset << ": " << r->degeneracy();
    EXPECT_NEAR(r->offset_s, offset, 0.003) << offset;
  }
}

TEST(ClockAlignment, NoisierDataGiveALargerUncertaintyThatStillCoversTheError) {
  const HandMotion motion(13);
  const ClockSeries quiet_ref = device_file(motion, 20.0, 120.0, 40.0, Eigen::Isometry3d::Identity(), 0.05, 5);
  const ClockSeries quiet_mov = device_file(motion, 2.7, 150.0, 20.0, polaris_frame(), 0.05, 6);
  const ClockSeries noisy_ref = device_file(motion, 20.0, 120.0, 40.0, Eigen::Isometry3d::Identity(), 2.0, 5);
  const ClockSeries noisy_mov = device_file(motion, 2.7, 150.0, 20.0, polaris_frame(), 2.0, 6);
  auto quiet = align(quiet_ref, quiet_mov);
  auto noisy = align(noisy_ref, noisy_mov);
  ASSERT_TRUE(quiet && noisy);
  EXPECT_TRUE(quiet->usable()) << quiet->degeneracy();
  EXPECT_TRUE(noisy->usable()) << noisy->degeneracy();
  EXPECT_GT(noisy->uncertainty_s, quiet->uncertainty_s);
  EXPECT_LT(noisy->correlation, quiet->correlation);
  EXPECT_NEAR(noisy->offset_s, 17.3, 0.01);
  EXPECT_LT(std::abs(noisy->offset_s - 17.3), 5.0 * noisy->uncertainty_s + 0.001);
}

TEST(ClockAlignment, AConstantSpeedStretchCarriesNoInformationButTheRestDoes) {
  // From true time 50 s to 90 s the point circles at a constant 60 mm/s: its speed does not
  // vary there, so only the hand motion before and after fixes the offset.
  const HandMotion hand(14);
  constexpr double kFrom = 50.0, kTo = 90.0, kRadius = 30.0, kSpeed = 60.0;
  const auto on_circle = [](double t) -> Eigen::Vector3d {
    const double phi = kSpeed / kRadius * (t - kFrom);
    return {kRadius * (std::cos(phi) - 1.0), kRadius * std::sin(phi), 0.0};
  };
  const auto motion = [&](double t) -> Eigen::Vector3d {
    if (t < kFrom) return hand(t);
    if (t <= kTo) return hand(kFrom) + on_circle(t);
    return hand(t - (kTo - kFrom)) + on_circle(kTo);  // the hand motion resumes where the circle ended
  };
  const ClockSeries reference = device_file(motion, 20.0, 120.0, 40.0, Eigen::Isometry3d::Identity(), 0.3, 7);
  const ClockSeries moving = device_file(motion, 2.7, 150.0, 20.0, polaris_frame(), 0.1, 8);
  auto r = align(reference, moving);
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_TRUE(r->usable()) << r->degeneracy();
  EXPECT_NEAR(r->offset_s, 17.3, 0.005);
}

TEST(ClockAlignment, ConstantSpeedAllAlongIsTooLittleMotion) {
  const auto circle = [](double t) -> Eigen::Vector3d {
    return {40.0 * std::cos(1.5 * t), 40.0 * std::sin(1.5 * t), -250.0};  // 60 mm/s all the time
  };
  const ClockSeries reference = device_file(circle, 20.0, 120.0, 40.0, Eigen::Isometry3d::Identity(), 0.1, 9);
  const ClockSeries moving = device_file(circle, 2.7, 150.0, 20.0, polaris_frame(), 0.1, 10);
  auto r = align(reference, moving);
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_FALSE(r->usable());
  EXPECT_THAT(r->degeneracy(), HasSubstr("too little motion"));
}

TEST(ClockAlignment, NoMotionIsDegenerateNotAFailure) {
  const auto still = [](double) -> Eigen::Vector3d { return {10.0, -20.0, -250.0}; };
  for (const double noise : {0.0, 0.3}) {
    const ClockSeries reference = device_file(still, 20.0, 60.0, 40.0, Eigen::Isometry3d::Identity(), noise, 11);
    const ClockSeries moving = device_file(still, 2.7, 60.0, 20.0, polaris_frame(), noise, 12);
    auto r = align(reference, moving);
    ASSERT_TRUE(r) << r.error().message;
    EXPECT_FALSE(r->usable()) << noise;
    EXPECT_THAT(r->degeneracy(), HasSubstr("too little motion")) << noise;
    EXPECT_LT(r->reference_speed_sd_mm_s, 5.0);
  }
}

TEST(ClockAlignment, PeriodicMotionIsAmbiguous) {
  // A back-and-forth of period 2 s with a varying speed: every 2 s fits as well.
  const auto swing = [](double t) -> Eigen::Vector3d { return {50.0 * std::sin(std::numbers::pi * t), 0.0, -250.0}; };
  const ClockSeries reference = device_file(swing, 20.0, 120.0, 40.0, Eigen::Isometry3d::Identity(), 0.2, 13);
  const ClockSeries moving = device_file(swing, 2.7, 150.0, 20.0, polaris_frame(), 0.1, 14);
  auto r = align(reference, moving);
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_FALSE(r->usable());
  EXPECT_THAT(r->degeneracy(), HasSubstr("ambiguous"));
  EXPECT_GT(r->second_peak_correlation, 0.9 * r->coarse_correlation);
}

TEST(ClockAlignment, AnOffsetBeyondTheSearchedRangeIsNotUsable) {
  const HandMotion motion(15);
  const ClockSeries reference = device_file(motion, 100.0, 120.0, 40.0, Eigen::Isometry3d::Identity(), 0.2, 16);
  const ClockSeries moving = device_file(motion, 25.0, 200.0, 20.0, polaris_frame(), 0.1, 17);  // 75 s
  ClockAlignmentOptions narrow;
  auto r = align(reference, moving, narrow);
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_FALSE(r->usable()) << r->offset_s;

  ClockAlignmentOptions wide;
  wide.max_offset_s = 90.0;
  auto found = align(reference, moving, wide);
  ASSERT_TRUE(found) << found.error().message;
  EXPECT_TRUE(found->usable()) << found->degeneracy();
  EXPECT_NEAR(found->offset_s, 75.0, 0.003);
}

TEST(ClockAlignment, BadOptionsAndSeriesAreRefused) {
  const HandMotion motion(16);
  const ClockSeries a = device_file(motion, 20.0, 60.0, 40.0, Eigen::Isometry3d::Identity(), 0.1, 18);
  const ClockSeries b = device_file(motion, 10.0, 60.0, 20.0, Eigen::Isometry3d::Identity(), 0.1, 19);
  const auto refused = [&](const ClockAlignmentOptions& o, const std::string& name) {
    auto r = align(a, b, o);
    ASSERT_FALSE(r) << name;
    EXPECT_EQ(r.error().code, ErrorCode::InvalidArgument);
    EXPECT_THAT(r.error().message, HasSubstr(name));
  };
  ClockAlignmentOptions o;
  o.max_offset_s = std::nan("");
  refused(o, "max_offset_s");
  o = {};
  o.coarse_step_s = 20.0;
  refused(o, "coarse_step_s");
  o = {};
  o.coarse_speed_window_s = 0.0;
  refused(o, "coarse_speed_window_s");
  o = {};
  o.min_overlap_fraction = 1.5;
  refused(o, "min_overlap_fraction");
  o = {};
  o.max_second_peak_ratio = 0.0;
  refused(o, "max_second_peak_ratio");
  o = {};
  o.refine.max_lag_s = 0.01;
  refused(o, "refine.max_lag_s");
  o = {};
  o.segments = 2;
  refused(o, "segments 2");

  ClockSeries backwards = b;
  std::swap(backwards.t[5], backwards.t[6]);
  auto r = align(a, backwards);
  ASSERT_FALSE(r);
  EXPECT_THAT(r.error().message, HasSubstr("moving series: time"));
  ClockSeries unequal = a;
  unequal.p.pop_back();
  auto u = align(unequal, b);
  ASSERT_FALSE(u);
  EXPECT_THAT(u.error().message, HasSubstr("reference series has"));
}

}  // namespace
}  // namespace hybridtrack::registration
