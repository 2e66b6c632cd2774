// The paper's acquisition cycle (Fig. 1) case by case, and its invariants.
#include "hybridtrack/fusion/arbitration.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

namespace hybridtrack::fusion {
namespace {

constexpr double kNow = 10.0;

Candidate candidate(TrackingStatus status, double age_s, double error_mm, double x_mm) {
  Candidate c;
  c.present = true;
  c.t_s = kNow - age_s;
  c.status = status;
  c.error_mm = error_mm;
  c.T_ref_tool = *Pose::from_quaternion(Eigen::Quaterniond::Identity(), Eigen::Vector3d(x_mm, 0.0, 0.0));
  return c;
}

const Candidate kOpticalOk = candidate(TrackingStatus::Ok, 0.01, 0.3, 1.0);
const Candidate kEmOk = candidate(TrackingStatus::Ok, 0.005, 1.2, 2.0);

TEST(Arbitration, OpticalIsServedWheneverItCanDeliver) {
  const ToolPose p = arbitrate(3, kNow, kOpticalOk, kEmOk);
  EXPECT_EQ(p.tool, 3u);
  EXPECT_EQ(p.t_s, kNow);
  EXPECT_EQ(p.source, Source::Optical);
  EXPECT_EQ(p.status, TrackingStatus::Ok);
  EXPECT_EQ(p.T_ref_tool.translation().x(), 1.0);
  EXPECT_EQ(p.error_bound_mm, 0.3);
  EXPECT_NEAR(p.age_s, 0.01, 1e-12);
}

TEST(Arbitration, ValidEmBridgesWhenTheOpticalTrackerCannotDeliver) {
  for (const Candidate& optical : {candidate(TrackingStatus::Missing, 0.01, INFINITY, 0.0),  // occluded
                                   candidate(TrackingStatus::Ok, 0.08, 0.3, 1.0),            // too old
                                   candidate(TrackingStatus::Ok, 0.01, 2.5, 1.0),            // bound too large
                                   Candidate{}}) {                                           // never seen
    const ToolPose p = arbitrate(0, kNow, optical, kEmOk);
    EXPECT_EQ(p.source, Source::Em);
    EXPECT_EQ(p.status, TrackingStatus::Ok);
    EXPECT_EQ(p.T_ref_tool.translation().x(), 2.0);
    EXPECT_EQ(p.error_bound_mm, 1.2);
  }
}

TEST(Arbitration, InvalidEmIsReportedWithItsReasonNeverAsOk) {
  const Candidate occluded = candidate(TrackingStatus::Missing, 0.01, INFINITY, 0.0);
  for (const TrackingStatus why : {TrackingStatus::Distorted, TrackingStatus::OutOfVolume}) {
    const ToolPose p = arbitrate(0, kNow, occluded, candidate(why, 0.005, 1.0, 2.0));
    EXPECT_EQ(p.source, Source::Em);
    EXPECT_EQ(p.status, why);
    EXPECT_EQ(p.T_ref_tool.translation().x(), 2.0) << "the measured pose goes with the reason";
  }
  const ToolPose uncertain = arbitrate(0, kNow, occluded, candidate(TrackingStatus::Ok, 0.005, 2.01, 2.0));
  EXPECT_EQ(uncertain.status, TrackingStatus::Uncertain);
  EXPECT_EQ(uncertain.error_bound_mm, 2.01);
}

TEST(Arbitration, WithNoValidDataTheOpticalPoseIsShownFirst) {
  const ToolPose p = arbitrate(0, kNow, candidate(TrackingStatus::Ok, 0.01, 3.0, 1.0),
                               candidate(TrackingStatus::Distorted, 0.0, 1.0, 2.0));
  EXPECT_EQ(p.source, Source::Optical);
  EXPECT_EQ(p.status, TrackingStatus::Uncertain);
}

TEST(Arbitration, NothingMeasuredIsMissingWithoutABound) {
  const ToolPose p = arbitrate(0, kNow, Candidate{}, Candidate{});
  EXPECT_EQ(p.status, TrackingStatus::Missing);
  EXPECT_EQ(p.source, Source::None);
  EXPECT_TRUE(std::isinf(p.error_bound_mm));
  EXPECT_TRUE(std::isinf(p.age_s));
  const ToolPose q = arbitrate(0, kNow, candidate(TrackingStatus::Missing, 0.0, INFINITY, 0.0),
                               candidate(TrackingStatus::Invalid, 0.0, INFINITY, 0.0));
  EXPECT_EQ(q.status, TrackingStatus::Missing);
}

TEST(Arbitration, OldPosesAreStaleThenMissing) {
  ArbitrationOptions o;
  o.missing_after_s = 0.5;
  const Candidate old_optical = candidate(TrackingStatus::Ok, 0.30, 0.3, 1.0);
  const Candidate older_em = candidate(TrackingStatus::Ok, 0.40, 1.0, 2.0);
  ToolPose p = arbitrate(0, kNow, old_optical, older_em, o);
  EXPECT_EQ(p.status, TrackingStatus::Stale);
  EXPECT_EQ(p.source, Source::Optical) << "the newest pose";
  EXPECT_NEAR(p.age_s, 0.30, 1e-12);
  p = arbitrate(0, kNow + 0.25, old_optical, older_em, o);
  EXPECT_EQ(p.status, TrackingStatus::Missing);
  // Occluded now, the last EM pose 0.2 s old: stale, not missing yet.
  p = arbitrate(0, kNow, candidate(TrackingStatus::Missing, 0.0, INFINITY, 0.0),
                candidate(TrackingStatus::Ok, 0.2, 1.0, 2.0), o);
  EXPECT_EQ(p.status, TrackingStatus::Stale);
  EXPECT_EQ(p.source, Source::Em);
}

TEST(Arbitration, ACandidateFromTheFutureCountsAsCurrent) {
  const ToolPose p = arbitrate(0, kNow, candidate(TrackingStatus::Ok, -0.002, 0.3, 1.0), kEmOk);
  EXPECT_EQ(p.status, TrackingStatus::Ok);
  EXPECT_EQ(p.age_s, 0.0);
}

TEST(Arbitration, OkIsServedOnlyCurrentAndWithinTheLimit) {
  // Property over random candidates: an Ok pose is current, within the limit and from an Ok
  // candidate of its source; the optical one whenever that qualifies.
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> age(-0.01, 0.6), error(0.0, 4.0);
  std::bernoulli_distribution recent(0.5);
  std::uniform_int_distribution<int> status(0, 6);
  const ArbitrationOptions o;
  int served_ok = 0;
  for (int k = 0; k < 20000; ++k) {
    // Half the candidates recent (0-0.1 s), the rest of any age up to 0.6 s.
    const auto draw_age = [&] { return recent(rng) ? 0.1 * age(rng) / 0.6 : age(rng); };
    const Candidate optical = candidate(static_cast<TrackingStatus>(status(rng)), draw_age(), error(rng), 1.0);
    const Candidate em = candidate(static_cast<TrackingStatus>(status(rng)), draw_age(), error(rng), 2.0);
    const ToolPose p = arbitrate(0, kNow, optical, em, o);
    const auto qualifies = [&](const Candidate& c, double max_age) {
      return c.status == TrackingStatus::Ok && kNow - c.t_s <= max_age && c.error_mm <= o.error_limit_mm;
    };
    if (qualifies(optical, o.max_optical_age_s)) {
      ASSERT_EQ(p.source, Source::Optical);
      ASSERT_EQ(p.status, TrackingStatus::Ok);
    } else if (qualifies(em, o.max_em_age_s)) {
      ASSERT_EQ(p.source, Source::Em);
      ASSERT_EQ(p.status, TrackingStatus::Ok);
    } else {
      ASSERT_NE(p.status, TrackingStatus::Ok);
    }
    if (p.status == TrackingStatus::Ok) {
      ++served_ok;
      ASSERT_LE(p.error_bound_mm, o.error_limit_mm);
    }
  }
  EXPECT_GT(served_ok, 500);
}

TEST(Arbitration, OptionsAreValidatedNamingTheField) {
  EXPECT_TRUE(validate(ArbitrationOptions{}));
  ArbitrationOptions o;
  o.error_limit_mm = 0.0;
  ASSERT_FALSE(validate(o));
  EXPECT_NE(validate(o).error().message.find("error_limit_mm 0"), std::string::npos);
  o = {};
  o.max_optical_age_s = NAN;
  EXPECT_NE(validate(o).error().message.find("max_optical_age_s nan"), std::string::npos);
  o = {};
  o.max_em_age_s = -1.0;
  EXPECT_NE(validate(o).error().message.find("max_em_age_s -1"), std::string::npos);
  o = {};
  o.missing_after_s = 0.01;
  EXPECT_NE(validate(o).error().message.find("missing_after_s 0.01"), std::string::npos);
}

}  // namespace
}  // namespace hybridtrack::fusion
