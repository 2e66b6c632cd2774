// ToolEstimator in both modes: the arbitration baseline's basic cases; in fused mode
// occlusion bridging with the online bias, hand-over continuity, staleness, distortion and
// the refusal of uncorrected EM without a bias.
#include "hybridtrack/fusion/tool_estimator.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <iterator>
#include <limits>
#include <random>
#include <vector>

#include "fusion_test_support.hpp"
#include "hybridtrack/core/numbers.hpp"

namespace hybridtrack::fusion {
namespace {

using testing::make_pose;
using testing::gaussian3;

/// A slowly moving tool (under 8 mm/s, a few deg/s).
Pose truth_at(double t) {
  return make_pose(
      quaternion_exp(Eigen::Vector3d(0.2 * std::sin(0.2 * t), 0.1 * std::cos(0.3 * t), 0.3 + 0.05 * t)),
      Eigen::Vector3d(15.0 * std::sin(0.4 * t), 10.0 * std::sin(0.3 * t + 0.5), -280.0 + 5.0 * std::sin(0.5 * t)));
}

constexpr int kEmHz = 150;                      // EM cycles per second; the optics run at a third of it
constexpr double kOpticalSigma = 0.1;           // per axis (mm)
constexpr double kEmSigma = 0.3;                // per axis (mm)
constexpr double kEmSigmaRad = 0.003;           // per axis (rad)
const Eigen::Vector3d kEmBias(1.5, -1.0, 0.5);  // |b| = 1.87 mm

double t_of_tick(int tick) {
  return static_cast<double>(tick) / kEmHz;
}

EmToolMeasurement em_measurement(double t, const Eigen::Vector3d& bias, TrackingStatus status, std::mt19937_64& rng,
                                 double sigma_mm = kEmSigma) {
  const Pose T = truth_at(t);
  EmToolMeasurement m;
  m.t_s = t;
  m.status = status;
  m.T_ref_tool =
      make_pose(quaternion_exp(gaussian3(rng, kEmSigmaRad)) * T.rotation(), T.translation() + bias + gaussian3(rng, sigma_mm));
  m.sigma_mm = sigma_mm;
  m.sigma_rad = kEmSigmaRad;
  m.sensors = 3;
  return m;
}

/// A noise-free EM measurement of the tool at `t` (0.1 mm, 0.002 rad per axis stated).
EmToolMeasurement exact_em_at(double t, TrackingStatus status) {
  EmToolMeasurement m;
  m.t_s = t;
  m.T_ref_tool = truth_at(t);
  m.sigma_mm = 0.1;
  m.sigma_rad = 0.002;
  m.status = status;
  return m;
}

struct Served {
  double t = 0.0;
  bool after_optical = false;  ///< served right after an optical measurement (else after EM)
  bool optical_seen = false;   ///< that optical measurement was Ok
  ToolPose pose;
  double error_mm = 0.0;  ///< distance from the truth at t
};

/// What the devices do at time t.
struct Script {
  std::function<bool(double)> optical_visible = [](double) { return true; };
  std::function<Eigen::Vector3d(double)> em_bias = [](double) { return kEmBias; };
  std::function<TrackingStatus(double)> em_status = [](double) { return TrackingStatus::Ok; };
  double em_sigma_mm = kEmSigma;  ///< per-axis noise, as given and as simulated
  double optical_sigma_mm = kOpticalSigma;
  /// The calibration's local error where the EM sensors are (mm; NaN: no map).
  std::function<double(double)> calibration_error_mm = [](double) { return kNaN; };
};

/// Feeds ticks [from, to): EM every tick, optics every third, each followed by a serve at
/// its measurement time (as the engine does: EM first on a shared time).
void run(ToolEstimator& est, int from, int to, const Script& script, std::mt19937_64& rng,
         std::vector<Served>& served) {
  for (int i = from; i < to; ++i) {
    const double t = t_of_tick(i);
    EmToolMeasurement m = em_measurement(t, script.em_bias(t), script.em_status(t), rng, script.em_sigma_mm);
    m.calibration_error_mm = script.calibration_error_mm(t);
    est.on_em(m);
    Served s;
    s.t = t;
    s.pose = est.serve(t);
    s.error_mm = translation_distance_mm(s.pose.T_ref_tool, truth_at(t));
    served.push_back(s);
    if (i % 3 != 0) continue;
    const bool visible = script.optical_visible(t);
    if (visible) {
      const Pose T = truth_at(t);
      est.on_optical(t,
                     make_pose(quaternion_exp(gaussian3(rng, 0.001)) * T.rotation(),
                               T.translation() + gaussian3(rng, script.optical_sigma_mm)),
                     TrackingStatus::Ok, script.optical_sigma_mm);
    } else {
      est.on_optical(t, Pose{}, TrackingStatus::Missing, kInf);
    }
    s.after_optical = true;
    s.optical_seen = visible;
    s.pose = est.serve(t);
    s.error_mm = translation_distance_mm(s.pose.T_ref_tool, truth_at(t));
    served.push_back(s);
  }
}

constexpr int kOcclusionStart = 5 * kEmHz;  // 5 s
constexpr int kOcclusionEnd = 8 * kEmHz;    // 8 s

bool in_occlusion(double t) {
  return t >= t_of_tick(kOcclusionStart) && t < t_of_tick(kOcclusionEnd);
}

/// The largest step between consecutive served poses beyond the true motion, over served
/// poses with t in [t0, t1].
double max_excess_step(const std::vector<Served>& served, double t0, double t1) {
  double worst = 0.0;
  for (std::size_t k = 1; k < served.size(); ++k) {
    if (served[k].t < t0 || served[k].t > t1) continue;
    const double step = translation_distance_mm(served[k].pose.T_ref_tool, served[k - 1].pose.T_ref_tool);
    const double motion = translation_distance_mm(truth_at(served[k].t), truth_at(served[k - 1].t));
    worst = std::max(worst, step - motion);
  }
  return worst;
}

// --- arbitration mode -----------------------------------------------------------------------

FusionOptions arbitration_options() {
  FusionOptions o;
  o.mode = FusionMode::Arbitration;
  return o;
}

TEST(ToolEstimatorArbitration, ACurrentOpticalPoseIsServedAsOptical) {
  ToolEstimator est(2, arbitration_options());
  const Pose T = truth_at(1.0);
  std::mt19937_64 rng(1);
  est.on_em(em_measurement(1.0, kEmBias, TrackingStatus::Ok, rng));
  est.on_optical(1.0, T, TrackingStatus::Ok, 0.1);
  const ToolPose p = est.serve(1.01);
  EXPECT_EQ(p.tool, 2u);
  EXPECT_EQ(p.source, Source::Optical);
  EXPECT_EQ(p.status, TrackingStatus::Ok);
  EXPECT_EQ(p.T_ref_tool.translation(), T.translation()) << "the optical pose itself, not filtered";
  EXPECT_NEAR(p.error_bound_mm, FusionOptions{}.bound_sigmas * 0.1, 1e-12);
  EXPECT_NEAR(p.age_s, 0.01, 1e-12);
  EXPECT_EQ(p.flags & kFlagOccluded, 0u);
  EXPECT_FALSE(est.filter().initialised()) << "no filter in arbitration mode";
}

TEST(ToolEstimatorArbitration, OpticalMissingAndEmOkServesEm) {
  ToolEstimator est(0, arbitration_options());
  EmToolMeasurement m;
  m.t_s = 2.0;
  m.status = TrackingStatus::Ok;
  m.T_ref_tool = truth_at(2.0);
  m.sigma_mm = 0.1;  // bound 4.03 * 0.1 + 1.5 allowance = 1.9 mm: within the 2 mm limit
  m.sigma_rad = 0.002;
  est.on_optical(2.0, Pose{}, TrackingStatus::Missing, kInf);
  est.on_em(m);
  const ToolPose p = est.serve(2.0);
  EXPECT_EQ(p.source, Source::Em);
  EXPECT_EQ(p.status, TrackingStatus::Ok);
  EXPECT_EQ(p.T_ref_tool.translation(), m.T_ref_tool.translation());
  EXPECT_NEAR(p.error_bound_mm, 4.03 * 0.1 + 1.5, 1e-12);
  EXPECT_NE(p.flags & kFlagOccluded, 0u);
  // A distorted EM pose is served with its reason, never Ok.
  m.status = TrackingStatus::Distorted;
  m.t_s = 2.01;
  est.on_em(m);
  const ToolPose d = est.serve(2.01);
  EXPECT_EQ(d.status, TrackingStatus::Distorted);
  EXPECT_NE(d.flags & kFlagEmDistorted, 0u);
}

// --- fused mode -----------------------------------------------------------------------------

TEST(ToolEstimatorFused, EmBridgesAnOcclusionWithTheBiasRemoved) {
  const FusionOptions o;
  ToolEstimator est(0, o);
  std::mt19937_64 rng(11);
  Script script;
  script.optical_visible = [](double t) { return !in_occlusion(t); };
  std::vector<Served> served;
  run(est, 0, kOcclusionEnd, script, rng, served);
  ASSERT_TRUE(est.bias().trusted());
  // The residual optical - EM is minus the EM error.
  EXPECT_LT((est.bias().position_mm() + kEmBias).norm(), 0.3);

  int checked = 0, ok = 0;
  double worst_error = 0.0, error_sum = 0.0;
  for (const Served& s : served) {
    if (!(s.t > t_of_tick(kOcclusionStart) + o.limits.max_optical_age_s + 1e-9)) continue;
    ++checked;
    ASSERT_EQ(s.pose.source, Source::Em) << s.t;
    ASSERT_NE(s.pose.flags & kFlagOccluded, 0u) << s.t;
    ASSERT_EQ(s.pose.status,
              s.pose.error_bound_mm <= o.limits.error_limit_mm ? TrackingStatus::Ok : TrackingStatus::Uncertain)
        << s.t << " bound " << s.pose.error_bound_mm;
    ASSERT_LT(s.error_mm, s.pose.error_bound_mm) << s.t;
    if (s.pose.status == TrackingStatus::Ok) ++ok;
    worst_error = std::max(worst_error, s.error_mm);
    error_sum += s.error_mm;
  }
  EXPECT_GT(checked, 500);
  EXPECT_GT(ok, checked / 2) << "Ok for most of the 3 s occlusion";
  // The 1.9 mm bias was removed: what is left is the filter's noise (EM 0.3 mm per axis).
  EXPECT_LT(error_sum / checked, 0.4);
  EXPECT_LT(worst_error, 1.0);
  EXPECT_GT(est.stats().em_fused, 0u);
  EXPECT_EQ(est.stats().em_distorted, 0u);
}

TEST(ToolEstimatorFused, WithoutTheOnlineBiasTheOcclusionErrorWouldBeTheBias) {
  // Control for the test above: the raw EM poses during the occlusion are ~1.9 mm off.
  std::mt19937_64 rng(11);
  double sum = 0.0;
  for (int i = 0; i < 100; ++i) {
    const double t = t_of_tick(kOcclusionStart + i);
    sum += translation_distance_mm(em_measurement(t, kEmBias, TrackingStatus::Ok, rng).T_ref_tool, truth_at(t));
  }
  EXPECT_GT(sum / 100.0, 1.5);
}

/// Index of the first pose served after an Ok optical measurement at or after t.
std::size_t first_optical_serve(const std::vector<Served>& served, double t) {
  for (std::size_t k = 1; k < served.size(); ++k) {
    if (served[k].t >= t && served[k].optical_seen) return k;
  }
  return served.size();
}

/// Index of the first pose served from source Em at or after t.
std::size_t first_em_serve(const std::vector<Served>& served, double t) {
  for (std::size_t k = 1; k < served.size(); ++k) {
    if (served[k].t >= t && served[k].pose.source == Source::Em) return k;
  }
  return served.size();
}

double excess_step(const std::vector<Served>& served, std::size_t k) {
  return translation_distance_mm(served[k].pose.T_ref_tool, served[k - 1].pose.T_ref_tool) -
         translation_distance_mm(truth_at(served[k].t), truth_at(served[k - 1].t));
}

TEST(ToolEstimatorFused, HandOversAreContinuousAndFlaggedWhenTheEmEstimateWasOff) {
  // During the occlusion the EM error drifts by 0.5 mm (ramped over its first second), which
  // the bias cannot see: when the optics return the estimate is 0.5 mm off and the step to
  // the optical track is smoothed out. Lower noise than above (EM 0.15 mm, optics 0.05 mm per
  // axis) so that the filter's own jitter between two serves stays well under 0.3 mm.
  const FusionOptions o;
  Script script;
  script.em_sigma_mm = 0.15;
  script.optical_sigma_mm = 0.05;
  script.optical_visible = [](double t) { return !in_occlusion(t); };
  const Eigen::Vector3d drift = 0.5 * Eigen::Vector3d(0.6, 0.0, 0.8);
  script.em_bias = [&](double t) {
    return Eigen::Vector3d(kEmBias + std::clamp(t - t_of_tick(kOcclusionStart), 0.0, 1.0) * drift);
  };
  const auto simulate = [&](const FusionOptions& options) {
    ToolEstimator est(0, options);
    std::mt19937_64 rng(12);
    std::vector<Served> served;
    run(est, 0, kOcclusionEnd + 2 * kEmHz, script, rng, served);
    return served;
  };
  const std::vector<Served> served = simulate(o);
  const double t_start = t_of_tick(kOcclusionStart), t_end = t_of_tick(kOcclusionEnd);

  // Around both source changes no step between consecutive served poses exceeds the true
  // motion by more than the filter's own jitter away from them (with this noise and the
  // default process noise, up to ~0.4 mm between two serves) or 0.3 mm.
  const double jitter =
      std::max(max_excess_step(served, 1.0, t_start - 0.2), max_excess_step(served, t_start + 0.5, t_end - 0.2));
  const double tolerance = std::max(0.3, jitter + 0.05);
  EXPECT_LT(max_excess_step(served, t_start - 0.1, t_start + 0.3), tolerance) << "jitter " << jitter;
  EXPECT_LT(max_excess_step(served, t_end - 0.1, t_end + 0.5), tolerance) << "jitter " << jitter;

  // Occlusion start: the first EM-only pose continues the last fused one.
  const std::size_t em_first = first_em_serve(served, t_start);
  ASSERT_LT(em_first, served.size());
  EXPECT_LT(excess_step(served, em_first), 0.05);
  EXPECT_NE(served[em_first].pose.flags & kFlagHandOver, 0u);

  // Optics back: the first pose served with them is a smoothed hand-over.
  const std::size_t back = first_optical_serve(served, t_end);
  ASSERT_LT(back, served.size());
  EXPECT_GT(served[back - 1].error_mm, 0.3) << "the EM estimate was off by the drift";
  EXPECT_NE(served[back].pose.flags & kFlagHandOver, 0u);
  EXPECT_EQ(served[back].pose.source, Source::Fused);
  EXPECT_LT(excess_step(served, back), 0.05) << "the output did not jump";
  EXPECT_LT(served[back].error_mm, served[back].pose.error_bound_mm) << "the bound covers the remaining offset";
  // The offset is gone handover_s later.
  bool cleared = false;
  for (const Served& s : served) {
    if (s.t > t_end + o.handover_s && s.t < t_end + o.handover_s + 0.1 && (s.pose.flags & kFlagHandOver) == 0) {
      cleared = true;
    }
  }
  EXPECT_TRUE(cleared);

  // Control: the same run without smoothing jumps by most of the 0.5 mm at that moment.
  FusionOptions unsmoothed = o;
  unsmoothed.handover_s = 0.0;
  const std::vector<Served> control = simulate(unsmoothed);
  ASSERT_EQ(control.size(), served.size());
  EXPECT_GT(excess_step(control, back), 0.25);
  EXPECT_EQ(control[back].pose.flags & kFlagHandOver, 0u);
}

TEST(ToolEstimatorFused, ALargeDisagreementJumpsImmediately) {
  // The EM error drifts by 3 mm during the occlusion (more than max_handover_mm): when the
  // optics return, the output jumps to them (the filter restarts) instead of being smoothed.
  const FusionOptions o;
  ASSERT_LT(o.max_handover_mm, 3.0);
  ToolEstimator est(0, o);
  std::mt19937_64 rng(13);
  Script script;
  script.optical_visible = [](double t) { return !in_occlusion(t); };
  const Eigen::Vector3d drift(0.0, 3.0, 0.0);
  script.em_bias = [&](double t) {
    return Eigen::Vector3d(kEmBias + std::clamp(t - t_of_tick(kOcclusionStart), 0.0, 2.0) / 2.0 * drift);
  };
  std::vector<Served> served;
  run(est, 0, kOcclusionEnd + kEmHz, script, rng, served);
  const double t_end = t_of_tick(kOcclusionEnd);
  const auto first_back =
      std::find_if(served.begin(), served.end(), [&](const Served& s) { return s.t >= t_end && s.optical_seen; });
  ASSERT_NE(first_back, served.end());
  EXPECT_GT(std::prev(first_back)->error_mm, 2.5) << "EM followed the drift";
  EXPECT_LT(first_back->error_mm, 0.4) << "on the optical pose at once";
  EXPECT_EQ(first_back->pose.flags & kFlagHandOver, 0u);
  EXPECT_GT(translation_distance_mm(first_back->pose.T_ref_tool, std::prev(first_back)->pose.T_ref_tool), 2.5);
  EXPECT_GE(est.stats().filter_restarts, 1u);
  EXPECT_NE(first_back->pose.flags & kFlagRegistrationDrift, 0u) << "the residual changed suddenly";
  // From then on the optical track: no 3 mm error left, and Ok poses within their bounds.
  double error_sum = 0.0;
  int n = 0;
  for (auto it = first_back; it != served.end(); ++it) {
    ASSERT_LT(it->error_mm, 1.0) << it->t;
    if (it->pose.status == TrackingStatus::Ok) {
      ASSERT_LT(it->error_mm, it->pose.error_bound_mm) << it->t;
    }
    error_sum += it->error_mm;
    ++n;
  }
  EXPECT_LT(error_sum / n, 0.3);
}

TEST(ToolEstimatorFused, WithoutMeasurementsThePoseTurnsStaleThenMissingNeverOk) {
  const FusionOptions o;
  ToolEstimator est(0, o);
  std::mt19937_64 rng(14);
  std::vector<Served> served;
  run(est, 0, 3 * kEmHz + 1, Script{}, rng, served);
  const double t0 = t_of_tick(3 * kEmHz);  // the last EM and optical measurements
  const ToolPose fresh = est.serve(t0 + 0.01);
  EXPECT_EQ(fresh.status, TrackingStatus::Ok);
  EXPECT_NE(fresh.source, Source::None);
  const double max_age = std::max(o.limits.max_optical_age_s, o.limits.max_em_age_s);
  Pose held;
  bool have_held = false;
  int stale = 0, missing = 0;
  for (double dt = max_age + 0.005; dt < 1.5; dt += 0.01) {
    const ToolPose p = est.serve(t0 + dt);
    ASSERT_NE(p.status, TrackingStatus::Ok) << dt;
    EXPECT_NEAR(p.age_s, dt, 1e-9);
    if (dt < o.limits.missing_after_s - 1e-9) {
      ASSERT_EQ(p.status, TrackingStatus::Stale) << dt;
      EXPECT_NE(p.source, Source::None);
      EXPECT_LT(translation_distance_mm(p.T_ref_tool, truth_at(t0)), 0.5);
      if (have_held) {
        EXPECT_LT(translation_distance_mm(p.T_ref_tool, held), 1e-9) << "held, not extrapolated";
      }
      held = p.T_ref_tool;
      have_held = true;
      ++stale;
    } else if (dt > o.limits.missing_after_s + 1e-9) {
      ASSERT_EQ(p.status, TrackingStatus::Missing) << dt;
      EXPECT_EQ(p.source, Source::None);
      EXPECT_TRUE(std::isinf(p.error_bound_mm));
      ++missing;
    }
  }
  EXPECT_GT(stale, 30);
  EXPECT_GT(missing, 50);
}

/// A settled fused track, then the optics blocked from 5 s and every EM pose flagged
/// Distorted from 5.5 s.
std::vector<Served> distorted_during_occlusion(ToolEstimator& est) {
  std::mt19937_64 rng(15);
  Script script;
  script.optical_visible = [](double t) { return !in_occlusion(t); };
  script.em_status = [](double t) {
    return t >= t_of_tick(kOcclusionStart) + 0.5 ? TrackingStatus::Distorted : TrackingStatus::Ok;
  };
  std::vector<Served> served;
  run(est, 0, kOcclusionEnd, script, rng, served);
  return served;
}

TEST(ToolEstimatorFused, DistortedEmDuringAnOcclusionIsNeverOkAndFlagged) {
  const FusionOptions o;
  ToolEstimator est(0, o);
  const std::vector<Served> served = distorted_during_occlusion(est);
  const double t_distorted = t_of_tick(kOcclusionStart) + 0.5;
  EXPECT_GT(est.stats().em_distorted, 300u);
  int checked = 0, distorted = 0;
  for (const Served& s : served) {
    if (s.t < t_distorted) continue;
    ++checked;
    ASSERT_NE(s.pose.status, TrackingStatus::Ok) << s.t;
    ASSERT_NE(s.pose.flags & kFlagEmDistorted, 0u) << s.t;
    ASSERT_NE(s.pose.flags & kFlagOccluded, 0u) << s.t;
    // While the estimate is current (the last undistorted EM pose is at most max_em_age_s
    // old) the reason served is the distortion.
    if (s.t - (t_distorted - 1.0 / kEmHz) <= o.limits.max_em_age_s - 1e-9) {
      EXPECT_EQ(s.pose.status, TrackingStatus::Distorted) << s.t - t_distorted;
      ++distorted;
    }
  }
  EXPECT_GT(checked, 300);
  EXPECT_GT(distorted, 3);
}

// Known deviation (reported, not fixed here): the issue asks for status Distorted for as long
// as the EM stream is current but flagged; serve_fused checks "nothing fused for max ages"
// (-> Stale, after missing_after_s Missing) before the distortion, so from max_em_age_s after
// the last undistorted EM pose the status is Stale, then Missing (source None), while every
// EM measurement is 1/150 s old and flagged. Enable when that is settled.
TEST(ToolEstimatorFused, DistortedEmThroughoutAnOcclusionIsServedDistorted) {
  const FusionOptions o;
  ToolEstimator est(0, o);
  const std::vector<Served> served = distorted_during_occlusion(est);
  for (const Served& s : served) {
    if (s.t < t_of_tick(kOcclusionStart) + 0.5) continue;
    ASSERT_EQ(s.pose.status, TrackingStatus::Distorted)
        << "t - distortion start = " << s.t - t_of_tick(kOcclusionStart) - 0.5;
  }
}

TEST(ToolEstimatorFused, UncorrectedEmWithoutAnEstablishedBiasIsNotUsed) {
  // An EM-only tool (never seen optically): an OutOfVolume EM pose has no bias and no field
  // correction, so it is not fused; the same pose corrected (Ok) is.
  const FusionOptions o;
  EmToolMeasurement m = exact_em_at(1.0, TrackingStatus::OutOfVolume);

  ToolEstimator out_of_volume(0, o);
  out_of_volume.on_em(m);
  const ToolPose p = out_of_volume.serve(1.0);
  EXPECT_NE(p.status, TrackingStatus::Ok);
  EXPECT_EQ(p.status, TrackingStatus::OutOfVolume);
  EXPECT_NE(p.flags & kFlagEmOutOfVolume, 0u);
  EXPECT_FALSE(out_of_volume.filter().initialised());
  EXPECT_EQ(out_of_volume.stats().em_fused, 0u);
  for (int k = 1; k < 20; ++k) {
    m.t_s = 1.0 + k * 0.01;
    m.T_ref_tool = truth_at(m.t_s);
    out_of_volume.on_em(m);
    ASSERT_NE(out_of_volume.serve(m.t_s).status, TrackingStatus::Ok);
  }

  ToolEstimator corrected(0, o);
  m.t_s = 1.0;
  m.T_ref_tool = truth_at(1.0);
  m.status = TrackingStatus::Ok;
  corrected.on_em(m);
  const ToolPose q = corrected.serve(1.0);
  EXPECT_TRUE(corrected.filter().initialised());
  EXPECT_EQ(q.source, Source::Em);
  EXPECT_EQ(q.status, TrackingStatus::Ok);
  EXPECT_NEAR(q.error_bound_mm, o.bound_sigmas * 0.1 + o.calibration_allowance_mm, 1e-9);
}

TEST(ToolEstimatorFused, EmWithoutABiasCarriesTheLocalCalibrationErrorWhereItIs) {
  // An EM-only tool: its bound's systematic part is the calibration's local error where its
  // sensors are, the global allowance where the calibration has no map.
  const FusionOptions o;
  const auto served_with = [&](double local_mm) {
    ToolEstimator est(0, o);
    EmToolMeasurement m = exact_em_at(1.0, TrackingStatus::Ok);
    m.calibration_error_mm = local_mm;
    est.on_em(m);
    return est.serve(1.0);
  };
  const ToolPose smooth = served_with(0.4);
  EXPECT_EQ(smooth.status, TrackingStatus::Ok);
  EXPECT_NEAR(smooth.error_bound_mm, o.bound_sigmas * 0.1 + 0.4, 1e-9);
  EXPECT_EQ(smooth.flags & kFlagCalibrationError, 0u);

  const ToolPose rough = served_with(1.8);  // 0.403 + 1.8 > 2 mm
  EXPECT_EQ(rough.status, TrackingStatus::Uncertain);
  EXPECT_NEAR(rough.error_bound_mm, o.bound_sigmas * 0.1 + 1.8, 1e-9);
  EXPECT_NE(rough.flags & kFlagCalibrationError, 0u);

  const ToolPose no_map = served_with(kNaN);
  EXPECT_NEAR(no_map.error_bound_mm, o.bound_sigmas * 0.1 + o.calibration_allowance_mm, 1e-9);
}

TEST(ToolEstimatorFused, AHeldBiasCarriesTheRiseOfTheLocalErrorIntoARougherRegion) {
  // The same occlusion twice (same noise): once the tool stays where the calibration's local
  // error is 0.3 mm, once it goes on to a region of 1.5 mm from 6 s. The held bias absorbed
  // the residual where it was seen; the rougher region adds 1.2 mm to the bound.
  const FusionOptions o;
  Script stays;
  stays.optical_visible = [](double t) { return !in_occlusion(t); };
  stays.calibration_error_mm = [](double) { return 0.3; };
  Script moves = stays;
  moves.calibration_error_mm = [](double t) { return t >= 6.0 ? 1.5 : 0.3; };
  ToolEstimator a(0, o), b(0, o);
  std::mt19937_64 rng_a(31), rng_b(31);
  std::vector<Served> served_a, served_b;
  run(a, 0, kOcclusionEnd, stays, rng_a, served_a);
  run(b, 0, kOcclusionEnd, moves, rng_b, served_b);
  ASSERT_EQ(served_a.size(), served_b.size());
  int compared = 0, flagged = 0;
  for (std::size_t k = 0; k < served_a.size(); ++k) {
    const double t = served_a[k].t;
    if (!in_occlusion(t) || t < t_of_tick(kOcclusionStart) + o.limits.max_optical_age_s + 1e-9) continue;
    const ToolPose& pa = served_a[k].pose;
    const ToolPose& pb = served_b[k].pose;
    ASSERT_EQ(pa.source, Source::Em) << t;
    const double expected = t >= 6.0 ? 1.2 : 0.0;
    ASSERT_NEAR(pb.error_bound_mm - pa.error_bound_mm, expected, 1e-9) << t;
    if (pa.status == TrackingStatus::Ok && pb.status != TrackingStatus::Ok) {
      ++flagged;
      ASSERT_NE(pb.flags & kFlagCalibrationError, 0u) << t;
    }
    ++compared;
  }
  EXPECT_GT(compared, 300);
  EXPECT_GT(flagged, 0) << "some poses Ok in the smooth region are not in the rough one";
}

TEST(ToolEstimatorFused, OutOfVolumeEmDuringAnOcclusionBeforeTheBiasSettledIsNotUsed) {
  const FusionOptions o;
  ToolEstimator est(0, o);
  std::mt19937_64 rng(16);
  Script script;
  // Optics for 0.5 s only (less than settle_s), then occluded, EM outside the volume.
  script.optical_visible = [](double t) { return t < 0.5; };
  script.em_status = [](double t) { return t < 0.5 ? TrackingStatus::Ok : TrackingStatus::OutOfVolume; };
  std::vector<Served> served;
  run(est, 0, 2 * kEmHz, script, rng, served);
  EXPECT_FALSE(est.bias().trusted());
  for (const Served& s : served) {
    if (s.t > 0.5 + o.limits.max_optical_age_s) {
      ASSERT_NE(s.pose.status, TrackingStatus::Ok) << s.t;
    }
  }
}

TEST(ToolEstimatorFused, AFieldChangeSeenElsewhereStopsTheBridgeOfAnOccludedTool) {
  ToolEstimator est(0, FusionOptions{});
  std::mt19937_64 rng(21);
  std::vector<Served> served;
  Script script;
  script.optical_visible = [](double t) { return !in_occlusion(t); };
  run(est, 0, kOcclusionStart + kEmHz, script, rng, served);  // 1 s into the occlusion
  ASSERT_EQ(served.back().pose.status, TrackingStatus::Ok) << "bridged with the held bias";
  // Another tool saw the field change at 6 s: the held bias is suspect, the bridge stops.
  est.distrust_bias(6.0, true);
  run(est, kOcclusionStart + kEmHz, kOcclusionEnd, script, rng, served);
  for (const Served& s : served) {
    if (s.t < 6.0 + 1e-9 || s.t >= t_of_tick(kOcclusionEnd)) continue;
    ASSERT_NE(s.pose.status, TrackingStatus::Ok) << s.t;
    ASSERT_NE(s.pose.flags & kFlagFieldChanged, 0u) << s.t;
  }
  // Seen again, the bias restarts and settles; the optics serve Ok meanwhile.
  run(est, kOcclusionEnd, kOcclusionEnd + 2 * kEmHz, script, rng, served);
  EXPECT_EQ(served.back().pose.status, TrackingStatus::Ok);
  EXPECT_EQ(served.back().pose.flags & kFlagFieldChanged, 0u);
  EXPECT_FALSE(est.bias().distrusted());
}

TEST(ToolEstimatorFused, AFieldChangeWhileTheOpticsSeeTheToolResettlesItsBiasOnce) {
  const FusionOptions o;
  ToolEstimator est(0, o);
  std::mt19937_64 rng(22);
  std::vector<Served> served;
  run(est, 0, 3 * kEmHz, Script{}, rng, served);
  ASSERT_TRUE(est.bias().trusted());
  const double t_change = t_of_tick(3 * kEmHz - 1);
  // Later reports of a change already reported leave the bias.
  est.distrust_bias(t_change, false);
  EXPECT_TRUE(est.bias().trusted());
  EXPECT_FALSE(est.bias().settling());
  EXPECT_FALSE(est.bias().distrusted());
  // A new change: the bias keeps following the optics but is not held until settled.
  est.distrust_bias(t_change, true);
  EXPECT_TRUE(est.bias().trusted());
  EXPECT_TRUE(est.bias().settling());
  EXPECT_EQ(est.serve(t_change).flags & kFlagFieldChanged, 0u) << "seen: nothing to warn of";
  // Occluded 0.2 s later, before it settled: no bridge with it.
  Script script;
  const double t_occluded = t_change + 0.2;
  script.optical_visible = [t_occluded](double t) { return t < t_occluded; };
  const std::size_t first = served.size();
  run(est, 3 * kEmHz, 5 * kEmHz, script, rng, served);
  int occluded = 0;
  for (std::size_t k = first; k < served.size(); ++k) {
    const Served& s = served[k];
    if (s.t < t_occluded + o.limits.max_optical_age_s) continue;
    ++occluded;
    ASSERT_NE(s.pose.status, TrackingStatus::Ok) << s.t;
    ASSERT_NE(s.pose.flags & kFlagFieldChanged, 0u) << s.t;
  }
  EXPECT_GT(occluded, kEmHz);
  EXPECT_TRUE(est.bias().distrusted()) << "dropped when the optics lost it";
  // Seen again from 5 s: it restarts and settles (1 s), then bridges the next occlusion (7 s on).
  script.optical_visible = [](double t) { return t >= 5.0 && t < 7.0; };
  run(est, 5 * kEmHz, 5 * kEmHz + kEmHz / 2, script, rng, served);
  EXPECT_FALSE(est.bias().trusted()) << "restarted at 5 s";
  run(est, 5 * kEmHz + kEmHz / 2, 7 * kEmHz + kEmHz / 2, script, rng, served);
  EXPECT_TRUE(est.bias().trusted());
  EXPECT_FALSE(est.bias().settling());
  EXPECT_EQ(served.back().pose.status, TrackingStatus::Ok) << "bridged with the settled bias";
}

TEST(ToolEstimatorFused, DetectorFlagsOnMostRecentCyclesAreAChangeOfTheFieldLoneOnesNot) {
  ToolEstimator est(0, FusionOptions{});
  std::mt19937_64 rng(23);
  EXPECT_TRUE(std::isinf(est.field_changed_s()));
  std::vector<Served> served;
  Script script;
  // Every 50th cycle flagged (2 %, a detector's false alarms) and two in a row at 2 s; then
  // every cycle from tick 400 (a steel instrument brought near).
  script.em_status = [](double t) {
    const int tick = static_cast<int>(std::lround(t * kEmHz));
    return tick % 50 == 7 || tick == 300 || tick == 301 || tick >= 400 ? TrackingStatus::Distorted
                                                                       : TrackingStatus::Ok;
  };
  run(est, 0, 400, script, rng, served);
  EXPECT_TRUE(std::isinf(est.field_changed_s())) << "lone flags are no change";
  run(est, 400, 450, script, rng, served);
  // The weighted share reaches 1/2 after ln 2 tau = 69 ms: the 11th flagged cycle at 150 Hz.
  EXPECT_GT(est.field_changed_s(), t_of_tick(408));
  EXPECT_LT(est.field_changed_s(), t_of_tick(449) + 1e-9);
  const double first = [&] {
    ToolEstimator probe(0, FusionOptions{});
    std::mt19937_64 r(23);
    std::vector<Served> s;
    for (int k = 0; k < 450; ++k) {
      run(probe, k, k + 1, script, r, s);
      if (std::isfinite(probe.field_changed_s())) return probe.field_changed_s();
    }
    return kInf;
  }();
  EXPECT_NEAR(first, t_of_tick(410), 1.5 / kEmHz);
}

TEST(ToolEstimator, ModesAndOptionsAreParsedAndValidated) {
  EXPECT_EQ(to_string(FusionMode::Arbitration), "arbitration");
  EXPECT_EQ(to_string(FusionMode::Fused), "fused");
  EXPECT_EQ(parse_fusion_mode("fused").value(), FusionMode::Fused);
  EXPECT_EQ(parse_fusion_mode("arbitration").value(), FusionMode::Arbitration);
  ASSERT_FALSE(parse_fusion_mode("kalman"));
  EXPECT_NE(parse_fusion_mode("kalman").error().message.find("'kalman'"), std::string::npos);
  EXPECT_TRUE(validate(FusionOptions{}));
  FusionOptions o;
  o.gate_nis = 0.0;
  ASSERT_FALSE(validate(o));
  EXPECT_NE(validate(o).error().message.find("gate_nis 0"), std::string::npos);
  o = {};
  o.handover_s = -1.0;
  EXPECT_NE(validate(o).error().message.find("handover_s -1"), std::string::npos);
  o = {};
  o.filter.max_lag_s = 0.0;
  EXPECT_NE(validate(o).error().message.find("max_lag_s"), std::string::npos);
  o = {};
  o.bias.jump_count = 0;
  EXPECT_NE(validate(o).error().message.find("jump_count"), std::string::npos);
  o = {};
  o.time_bound_s = -0.001;
  EXPECT_NE(validate(o).error().message.find("time_bound_s -0.001"), std::string::npos);
}

/// The served bound of a tool seen by the optics alone at 60 Hz for 2 s, moving along x at
/// `speed_mm_s`, with the clock's uncertainty `time_bound_s`.
ToolPose optical_only_pose(double speed_mm_s, double time_bound_s) {
  FusionOptions o;
  o.time_bound_s = time_bound_s;
  ToolEstimator est(0, o);
  std::mt19937_64 rng(11);
  ToolPose last;
  for (int k = 0; k <= 120; ++k) {
    const double t = k / 60.0;
    const Eigen::Vector3d p(speed_mm_s * t, 0.0, -300.0);
    est.on_optical(t, make_pose(Eigen::Quaterniond::Identity(), p + gaussian3(rng, 0.05)), TrackingStatus::Ok, 0.05);
    last = est.serve(t);
  }
  return last;
}

TEST(ToolEstimatorFused, TheClockUncertaintyTimesTheSpeedIsPartOfTheBound) {
  // 200 mm/s with a 10 ms clock bound: 2 mm more, so the pose is no longer Ok.
  const ToolPose moving = optical_only_pose(200.0, 0.010);
  const ToolPose moving_exact_clock = optical_only_pose(200.0, 0.0);
  EXPECT_NEAR(moving.error_bound_mm - moving_exact_clock.error_bound_mm, 2.0, 0.1);
  EXPECT_NEAR(moving.error_bound_systematic_mm - moving_exact_clock.error_bound_systematic_mm, 2.0, 0.1);
  EXPECT_EQ(moving_exact_clock.status, TrackingStatus::Ok);
  EXPECT_EQ(moving.status, TrackingStatus::Uncertain);
  // A still tool loses nothing to the clock.
  const ToolPose still = optical_only_pose(0.0, 0.010);
  const ToolPose still_exact_clock = optical_only_pose(0.0, 0.0);
  EXPECT_LT(still.error_bound_mm - still_exact_clock.error_bound_mm, 0.05);
  EXPECT_EQ(still.status, TrackingStatus::Ok);
}

}  // namespace
}  // namespace hybridtrack::fusion
