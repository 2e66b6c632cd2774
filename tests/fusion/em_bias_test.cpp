// EmBiasTracker: convergence to a known residual, settling, jumps and outliers, the bound's
// growth in time and space, and the rigid model against a registration change.
#include "fusion_test_support.hpp"
#include "hybridtrack/fusion/em_bias.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <numbers>
#include <random>

namespace hybridtrack::fusion {
namespace {

using testing::make_pose;
using testing::gaussian3;

constexpr double kSigmaOptical = 0.1;  // per axis (mm)
constexpr double kSigmaEm = 0.3;
constexpr double kRotOptical = 0.001;  // per axis (rad)
constexpr double kRotEm = 0.002;
constexpr double kRate = 50.0;  // optical frames per second

/// A static tool and an EM tracker whose pose is off by a constant residual: the optical
/// pose is the EM pose shifted by `b` and rotated by `B` (R_opt = B R_em).
struct ConstantResidual {
  Pose T_true = make_pose(quaternion_exp(Eigen::Vector3d(0.2, -0.4, 0.1)), Eigen::Vector3d(20.0, 10.0, -280.0));
  Eigen::Vector3d b{1.2, -0.8, 0.5};
  Eigen::Vector3d B{0.004, -0.006, 0.008};  // rotation vector (rad)

  [[nodiscard]] Pose em_noise_free(const Eigen::Vector3d& residual) const {
    return make_pose(quaternion_exp(-B) * T_true.rotation(), T_true.translation() - residual);
  }
  /// One observation with noise; `shift` is added to the residual.
  BiasObservation observe(EmBiasTracker& tracker, double t, std::mt19937_64& rng,
                          const Eigen::Vector3d& shift = Eigen::Vector3d::Zero()) const {
    const Pose em = em_noise_free(b + shift);
    const Pose T_em =
        make_pose(quaternion_exp(gaussian3(rng, kRotEm)) * em.rotation(), em.translation() + gaussian3(rng, kSigmaEm));
    const Pose T_opt = make_pose(quaternion_exp(gaussian3(rng, kRotOptical)) * T_true.rotation(),
                                 T_true.translation() + gaussian3(rng, kSigmaOptical));
    return tracker.observe(t, T_opt, T_em, kSigmaOptical, kSigmaEm);
  }
};

double t_of(int k) {
  return static_cast<double>(k) / kRate;
}

TEST(EmBiasTracker, ConvergesToAConstantResidualAndApplyCorrectsTheEmPose) {
  const ConstantResidual world;
  EmBiasTracker tracker;
  const Pose em = world.em_noise_free(world.b);
  EXPECT_EQ(tracker.apply(em).translation(), em.translation()) << "no observation yet: unchanged";
  std::mt19937_64 rng(1);
  for (int k = 0; k <= 150; ++k) (void)world.observe(tracker, t_of(k), rng);
  EXPECT_EQ(tracker.observations(), 151u);
  EXPECT_LT((tracker.position_mm() - world.b).norm(), 0.25);
  EXPECT_LT((tracker.rotation_rad() - world.B).norm(), 1.5e-3);
  const Pose corrected = tracker.apply(em);
  EXPECT_LT(translation_distance_mm(corrected, world.T_true), 0.25);
  EXPECT_LT(rotation_distance_rad(corrected, world.T_true), 1.5e-3);
  // Without correction the EM pose is off by |b| and |B|.
  EXPECT_NEAR(translation_distance_mm(em, world.T_true), world.b.norm(), 1e-9);
  EXPECT_NEAR(rotation_distance_rad(em, world.T_true), world.B.norm(), 1e-9);
  EXPECT_TRUE(tracker.trusted());
  EXPECT_FALSE(tracker.unusual());
  EXPECT_EQ(tracker.jumps(), 0u);
}

TEST(EmBiasTracker, IsTrustedOnlyAfterSettleSecondsOfObservations) {
  const ConstantResidual world;
  const EmBiasOptions o;
  EmBiasTracker tracker(o);
  EXPECT_FALSE(tracker.trusted());
  EXPECT_TRUE(std::isinf(tracker.bound_mm(0.0, world.T_true.translation())));
  std::mt19937_64 rng(2);
  const double t0 = 4.0;
  for (int k = 0; k <= 100; ++k) {
    const double t = t0 + t_of(k);
    (void)world.observe(tracker, t, rng);
    if (t - t0 < o.settle_s - 1e-9) {
      ASSERT_FALSE(tracker.trusted()) << "t - t0 = " << t - t0;
      ASSERT_TRUE(std::isinf(tracker.bound_mm(t, world.T_true.translation())));
    } else if (t - t0 > o.settle_s + 1e-9) {
      ASSERT_TRUE(tracker.trusted()) << "t - t0 = " << t - t0;
      ASSERT_TRUE(std::isfinite(tracker.bound_mm(t, world.T_true.translation())));
    }
  }
}

TEST(EmBiasTracker, ASuddenResidualChangeIsAJumpAndSettlesAgain) {
  const ConstantResidual world;
  const EmBiasOptions o;
  EmBiasTracker tracker(o);
  std::mt19937_64 rng(3);
  int k = 0;
  for (; k <= 150; ++k) (void)world.observe(tracker, t_of(k), rng);
  ASSERT_TRUE(tracker.trusted());
  const Eigen::Vector3d b_before = tracker.position_mm();
  // 10 sigma of the residual noise (per axis sqrt(0.1^2 + 0.3^2) = 0.32 mm).
  const Eigen::Vector3d shift(10.0 * std::hypot(kSigmaOptical, kSigmaEm), 0.0, 0.0);
  for (int n = 1; n < o.jump_count; ++n, ++k) {
    const BiasObservation obs = world.observe(tracker, t_of(k), rng, shift);
    EXPECT_FALSE(obs.jump);
    EXPECT_GT(obs.innovation_sigmas, 7.0);
    EXPECT_LT(obs.innovation_sigmas, 13.0);
    EXPECT_TRUE(tracker.unusual());
    EXPECT_FALSE(tracker.calm());
    EXPECT_EQ(tracker.jumps(), 0u);
    EXPECT_TRUE(tracker.trusted());
    EXPECT_EQ(tracker.position_mm(), b_before) << "an unusual residual is kept out of the mean";
  }
  const double t_jump = t_of(k);
  const BiasObservation jump = world.observe(tracker, t_jump, rng, shift);
  ++k;
  EXPECT_TRUE(jump.jump);
  EXPECT_EQ(tracker.jumps(), 1u);
  EXPECT_EQ(tracker.last_jump_s(), t_jump);
  EXPECT_FALSE(tracker.trusted());
  EXPECT_FALSE(tracker.unusual()) << "the bias restarted from the new residual";
  EXPECT_LT((tracker.position_mm() - (world.b + shift)).norm(), 1.5) << "restarted at the new residual";
  EXPECT_TRUE(std::isinf(tracker.bound_mm(t_jump, world.T_true.translation())));
  // At the new residual: untrusted until settle_s after the jump, then trusted, at b + shift.
  for (; k <= 400; ++k) {
    const double t = t_of(k);
    const BiasObservation obs = world.observe(tracker, t, rng, shift);
    ASSERT_FALSE(obs.jump) << t;
    if (t - t_jump < o.settle_s - 1e-9) {
      ASSERT_FALSE(tracker.trusted()) << t - t_jump;
    }
    if (t - t_jump > o.settle_s + 1e-9) {
      ASSERT_TRUE(tracker.trusted()) << t - t_jump;
    }
  }
  EXPECT_EQ(tracker.jumps(), 1u);
  EXPECT_LT((tracker.position_mm() - (world.b + shift)).norm(), 0.25);
}

TEST(EmBiasTracker, FewerUnusualResidualsThanJumpCountAreNoJumpAndDoNotMoveTheMean) {
  const ConstantResidual world;
  const EmBiasOptions o;
  ASSERT_GE(o.jump_count, 2);
  EmBiasTracker tracker(o);
  std::mt19937_64 rng(4);
  int k = 0;
  for (; k <= 150; ++k) (void)world.observe(tracker, t_of(k), rng);
  const Eigen::Vector3d b_before = tracker.position_mm();
  const Eigen::Vector3d r_before = tracker.rotation_rad();
  for (int round = 0; round < 5; ++round) {
    for (int n = 1; n < o.jump_count; ++n, ++k) {
      const BiasObservation obs = world.observe(tracker, t_of(k), rng, Eigen::Vector3d(0.0, -4.0, 0.0));
      EXPECT_FALSE(obs.jump);
      EXPECT_GT(obs.innovation_sigmas, o.jump_sigmas);
    }
    if (round == 0) {
      EXPECT_EQ(tracker.position_mm(), b_before);
      EXPECT_EQ(tracker.rotation_rad(), r_before);
    }
    for (int n = 0; n < 10; ++n, ++k) (void)world.observe(tracker, t_of(k), rng);
    EXPECT_FALSE(tracker.unusual());
  }
  EXPECT_EQ(tracker.jumps(), 0u);
  EXPECT_TRUE(tracker.trusted());
  EXPECT_LT((tracker.position_mm() - world.b).norm(), 0.25);
}

TEST(EmBiasTracker, TheBoundGrowsWithTimeHeldAndDistanceMoved) {
  const ConstantResidual world;
  const EmBiasOptions o;
  EmBiasTracker tracker(o);
  std::mt19937_64 rng(5);
  for (int k = 0; k <= 150; ++k) (void)world.observe(tracker, t_of(k), rng);
  ASSERT_TRUE(tracker.trusted());
  const double t_last = t_of(150);
  EXPECT_EQ(tracker.last_observation_s(), t_last);
  // The EM position of the last observation is not known exactly here (noise): take the
  // bound's minimum over time at a fixed position, then the known increments.
  const Eigen::Vector3d p = world.em_noise_free(world.b).translation();
  const double b0 = tracker.bound_mm(t_last, p);
  ASSERT_TRUE(std::isfinite(b0));
  EXPECT_GT(b0, 0.0);
  EXPECT_LT(b0, 1.0);
  EXPECT_NEAR(tracker.bound_mm(t_last + 10.0, p) - b0, o.drift_mm_s * 10.0, 1e-12);
  EXPECT_EQ(tracker.bound_mm(t_last - 1.0, p), b0) << "no credit for an earlier time";
  // Moving along a fixed direction far from the last position: a static tool has no
  // measured slope, so the bound grows by g + |b| / L per mm.
  ASSERT_TRUE(std::isnan(tracker.measured_slope()));
  const Eigen::Vector3d dir(0.0, 0.6, 0.8);
  const double slope = o.gradient + tracker.position_mm().norm() / o.length_scale_mm;
  const double at_100 = tracker.bound_mm(t_last, p + 100.0 * dir);
  const double at_150 = tracker.bound_mm(t_last, p + 150.0 * dir);
  EXPECT_GT(at_100, b0);
  EXPECT_NEAR(at_150 - at_100, 50.0 * slope, 0.05 * slope);  // |p_last - p| ~ 0.5 mm of noise
  EXPECT_GT(tracker.bound_mm(t_last + 5.0, p + 150.0 * dir), at_150);
}

TEST(EmBiasTracker, ARigidRegistrationChangeIsCorrectedAwayFromWhereItWasObserved) {
  // The EM frame is off by a rigid transform: a 1.5 deg rotation about a point c plus a
  // translation. The optical pose is T_delta T_em, so the residual depends on the position:
  // r(p) = (R - I)(p - c) + t. The tool moves within +-20 mm while observed; 50 mm away the
  // rigid model predicts the residual far better than a translation-only bias would.
  const Eigen::Vector3d c(50.0, 0.0, -250.0), t(0.8, -0.4, 0.3);
  const Eigen::Quaterniond R(
      Eigen::AngleAxisd(1.5 * std::numbers::pi / 180.0, Eigen::Vector3d(0.3, -0.5, 0.8).normalized()));
  const Pose T_delta = make_pose(R, c + t - R * c);  // p -> R (p - c) + c + t
  const auto truth_at = [](double s) {
    return make_pose(
        quaternion_exp(Eigen::Vector3d(0.3 * std::sin(0.5 * s), 0.2 * std::cos(0.4 * s), 0.1)),
        Eigen::Vector3d(20.0 * std::sin(0.9 * s), 15.0 * std::sin(1.3 * s + 1.0), -260.0 + 10.0 * std::sin(0.7 * s)));
  };
  EmBiasTracker tracker;
  std::mt19937_64 rng(6);
  Pose em_last;
  for (int k = 0; k <= 300; ++k) {
    const double s = t_of(k);
    const Pose T_true = truth_at(s);
    const Pose em = T_delta.inverse() * T_true;
    em_last = make_pose(quaternion_exp(gaussian3(rng, kRotEm)) * em.rotation(), em.translation() + gaussian3(rng, kSigmaEm));
    const Pose T_opt = make_pose(quaternion_exp(gaussian3(rng, kRotOptical)) * T_true.rotation(),
                                 T_true.translation() + gaussian3(rng, kSigmaOptical));
    const BiasObservation obs = tracker.observe(s, T_opt, em_last, kSigmaOptical, kSigmaEm);
    ASSERT_FALSE(obs.jump) << s;
  }
  ASSERT_TRUE(tracker.trusted());
  EXPECT_EQ(tracker.jumps(), 0u);
  // Per-axis sigma of the weighted mean of the rotation residuals: about 0.0004 rad.
  EXPECT_LT((tracker.rotation_rad() - T_delta.rotation_vector()).norm(), 2.5e-3);

  const Eigen::Vector3d p_new = em_last.translation() + 50.0 * Eigen::Vector3d(0.48, 0.6, 0.64);
  const Eigen::Vector3d r_true = T_delta * p_new - p_new;
  const double translation_only_error = (r_true - tracker.position_mm()).norm();
  const double rigid_error = (r_true - tracker.predicted_residual(p_new)).norm();
  EXPECT_GT(translation_only_error, 0.8) << "the rotation matters 50 mm away";
  EXPECT_LT(rigid_error, 0.25 * translation_only_error);
  EXPECT_LT(rigid_error, 0.3);
  // apply() uses the same model: the EM pose there is corrected onto the optical one.
  const Pose T_em_new = make_pose(em_last.rotation(), p_new);
  const Pose corrected = tracker.apply(T_em_new);
  EXPECT_LT(translation_distance_mm(corrected, T_delta * T_em_new), 0.3);
  EXPECT_LT(rotation_distance_rad(corrected, T_delta * T_em_new), 2.5e-3);
  // The bound there covers the rigid model's error.
  EXPECT_GT(tracker.bound_mm(t_of(300), p_new), rigid_error);
}

TEST(EmBiasTracker, AChangeSeenElsewhereDistrustsAHeldBiasUntilItSettlesAgain) {
  const ConstantResidual world;
  const EmBiasOptions o;
  EmBiasTracker tracker(o);
  std::mt19937_64 rng(9);
  for (int k = 0; k <= 100; ++k) (void)world.observe(tracker, t_of(k), rng);  // 0-2 s
  ASSERT_TRUE(tracker.trusted());
  // A change before the last observation is one this bias has seen: kept.
  tracker.distrust(t_of(99));
  EXPECT_TRUE(tracker.trusted());
  EXPECT_FALSE(tracker.distrusted());
  // After it (the tool occluded since 2 s): not trusted, no bound, no jump of its own.
  tracker.distrust(3.0);
  EXPECT_FALSE(tracker.trusted());
  EXPECT_TRUE(tracker.distrusted());
  EXPECT_TRUE(std::isinf(tracker.bound_mm(3.0, world.T_true.translation())));
  EXPECT_EQ(tracker.jumps(), 0u);
  // Seen again from 4 s, with the residual changed: it restarts from the new residual and
  // is trusted once it has settled.
  const Eigen::Vector3d shift(3.0, 0.0, -2.0);
  for (int k = 200; k <= 300; ++k) {
    const double t = t_of(k);
    (void)world.observe(tracker, t, rng, shift);
    if (t - 4.0 < o.settle_s - 1e-9) {
      ASSERT_TRUE(tracker.distrusted()) << t;
    }
  }
  EXPECT_TRUE(tracker.trusted());
  EXPECT_FALSE(tracker.distrusted());
  EXPECT_LT((tracker.position_mm() - (world.b + shift)).norm(), 0.3);
  EXPECT_EQ(tracker.jumps(), 0u);
}

TEST(EmBiasTracker, AChangeReportedWhileSeenLeavesTheMeanButItMustSettleAgainBeforeItIsHeld) {
  const ConstantResidual world;
  const EmBiasOptions o;
  EmBiasTracker tracker(o);
  tracker.resettle(0.0);  // nothing held: nothing to do
  EXPECT_FALSE(tracker.settling());
  std::mt19937_64 rng(10);
  for (int k = 0; k <= 100; ++k) (void)world.observe(tracker, t_of(k), rng);  // 0-2 s
  ASSERT_TRUE(tracker.trusted());
  EXPECT_FALSE(tracker.settling());
  const Eigen::Vector3d b = tracker.position_mm();
  const double bound = tracker.bound_mm(t_of(100), world.T_true.translation());
  tracker.resettle(t_of(100));
  EXPECT_TRUE(tracker.settling());
  EXPECT_TRUE(tracker.trusted()) << "it may still correct EM while the optics see the tool";
  EXPECT_FALSE(tracker.distrusted());
  EXPECT_EQ(tracker.position_mm(), b);
  EXPECT_EQ(tracker.bound_mm(t_of(100), world.T_true.translation()), bound);
  // Not observed (occluded): it stays settling however long.
  EXPECT_TRUE(tracker.settling());
  // Observed on: settled once settle_s of observations have passed since the report.
  for (int k = 101; k <= 200; ++k) {
    const double t = t_of(k);
    (void)world.observe(tracker, t, rng);
    ASSERT_EQ(tracker.settling(), t - t_of(100) < o.settle_s - 1e-9) << t;
    ASSERT_TRUE(tracker.trusted()) << t;
  }
  EXPECT_EQ(tracker.jumps(), 0u);
  // A report older than one already taken changes nothing; a newer one starts again.
  tracker.resettle(t_of(50));
  EXPECT_FALSE(tracker.settling());
  tracker.resettle(t_of(200));
  EXPECT_TRUE(tracker.settling());
  // Lost while settling: not held, and restarted (from the new residual) when seen again.
  tracker.abandon();
  EXPECT_FALSE(tracker.trusted());
  EXPECT_TRUE(tracker.distrusted());
  EXPECT_TRUE(std::isinf(tracker.bound_mm(t_of(200), world.T_true.translation())));
  const Eigen::Vector3d shift(0.0, 2.0, 0.0);
  for (int k = 300; k <= 400; ++k) {
    const double t = t_of(k);
    (void)world.observe(tracker, t, rng, shift);
    ASSERT_EQ(tracker.trusted(), t - t_of(300) >= o.settle_s - 1e-9) << t;
  }
  EXPECT_FALSE(tracker.distrusted());
  EXPECT_FALSE(tracker.settling());
  EXPECT_LT((tracker.position_mm() - (world.b + shift)).norm(), 0.3);
}

TEST(EmBiasTracker, ResetForgetsEverything) {
  const ConstantResidual world;
  EmBiasTracker tracker;
  std::mt19937_64 rng(7);
  for (int k = 0; k <= 100; ++k) (void)world.observe(tracker, t_of(k), rng);
  ASSERT_TRUE(tracker.trusted());
  tracker.reset();
  EXPECT_FALSE(tracker.trusted());
  EXPECT_EQ(tracker.observations(), 0u);
  EXPECT_EQ(tracker.position_mm(), Eigen::Vector3d::Zero());
  const Pose em = world.em_noise_free(world.b);
  EXPECT_EQ(tracker.apply(em).translation(), em.translation());
}

TEST(EmBiasTracker, NonFiniteObservationsAreIgnored) {
  EmBiasTracker tracker;
  const Pose T = ConstantResidual{}.T_true;
  const BiasObservation obs = tracker.observe(std::numeric_limits<double>::quiet_NaN(), T, T, 0.1, 0.3);
  EXPECT_FALSE(obs.jump);
  EXPECT_EQ(tracker.observations(), 0u);
}

TEST(EmBiasTracker, OptionsAreValidatedNamingTheField) {
  EXPECT_TRUE(validate(EmBiasOptions{}));
  EmBiasOptions o;
  o.jump_count = 0;
  ASSERT_FALSE(validate(o));
  EXPECT_NE(validate(o).error().message.find("jump_count 0"), std::string::npos);
  o = {};
  o.settle_s = -2.0;
  ASSERT_FALSE(validate(o));
  EXPECT_NE(validate(o).error().message.find("settle_s -2"), std::string::npos);
  o = {};
  o.length_scale_mm = std::numeric_limits<double>::infinity();
  EXPECT_NE(validate(o).error().message.find("length_scale_mm"), std::string::npos);
}

}  // namespace
}  // namespace hybridtrack::fusion
