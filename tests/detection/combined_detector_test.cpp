#include "hybridtrack/detection/combined_detector.hpp"

#include <gtest/gtest.h>

#include "detection_fixtures.hpp"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "hybridtrack/detection/device_quality_detector.hpp"
#include "hybridtrack/detection/optical_cross_check_detector.hpp"
#include "hybridtrack/detection/temporal_detector.hpp"

namespace hybridtrack::detection {
namespace {

using hybridtrack::detection::testing::clean_quality;
using hybridtrack::detection::testing::plate;
using hybridtrack::detection::testing::random_unit;

/// A detector that returns whatever decision it is told to, and counts its calls.
class Scripted final : public Detector {
 public:
  explicit Scripted(std::string name) : name_(std::move(name)) {}
  [[nodiscard]] std::string_view name() const override { return name_; }
  [[nodiscard]] std::string_view unit() const override { return "mm"; }
  [[nodiscard]] Decision evaluate(const BodySnapshot& /*snapshot*/) override {
    ++evaluations;
    return next;
  }
  void reset() override { ++resets; }

  Decision next;
  int evaluations = 0;
  int resets = 0;

 private:
  std::string name_;
};

Decision decision(bool evaluated, bool distorted, double statistic = 1.0) {
  Decision d;
  d.evaluated = evaluated;
  d.distorted = distorted;
  d.statistic = statistic;
  d.threshold = 2.0;
  return d;
}

/// Three scripted detectors, with raw pointers to script them.
struct Trio {
  CombinedDetector combined;
  std::array<Scripted*, 3> parts;
};

Trio make_trio() {
  std::vector<std::unique_ptr<Detector>> v;
  std::array<Scripted*, 3> parts{};
  const char* names[] = {"pair-distance", "shape", "temporal"};
  for (std::size_t k = 0; k < 3; ++k) {
    auto s = std::make_unique<Scripted>(names[k]);
    parts[k] = s.get();
    v.push_back(std::move(s));
  }
  auto c = CombinedDetector::create(std::move(v));
  EXPECT_TRUE(c) << c.error().message;
  return Trio{std::move(*c), parts};
}

const BodySnapshot kEmpty{};

TEST(CombinedDetector, FiresWhenAnyPartFiresAndRecordsTheReasons) {
  Trio t = make_trio();
  EXPECT_EQ(t.combined.size(), 3u);
  EXPECT_EQ(t.combined.detector(1).name(), "shape");

  for (Scripted* p : t.parts) p->next = decision(true, false);
  CombinedDecision c = t.combined.evaluate(kEmpty);
  EXPECT_FALSE(c.distorted);
  EXPECT_EQ(c.reasons, 0u);
  EXPECT_EQ(c.evaluated, 0b111u);
  EXPECT_EQ(c.count, 3u);
  EXPECT_EQ(t.combined.reasons_text(c), "");

  t.parts[1]->next = decision(true, true, 7.5);
  c = t.combined.evaluate(kEmpty);
  EXPECT_TRUE(c.distorted);
  EXPECT_EQ(c.reasons, 0b010u);
  EXPECT_EQ(t.combined.reasons_text(c), "shape");
  EXPECT_DOUBLE_EQ(c.decisions[1].statistic, 7.5);
  EXPECT_TRUE(c.decisions[1].distorted);
  EXPECT_FALSE(c.decisions[0].distorted);

  t.parts[0]->next = decision(true, true);
  t.parts[2]->next = decision(false, false);
  c = t.combined.evaluate(kEmpty);
  EXPECT_TRUE(c.distorted);
  EXPECT_EQ(c.reasons, 0b011u);
  EXPECT_EQ(c.evaluated, 0b011u);
  EXPECT_EQ(t.combined.reasons_text(c), "pair-distance+shape");

  t.parts[2]->next = decision(true, true);
  c = t.combined.evaluate(kEmpty);
  EXPECT_EQ(t.combined.reasons_text(c), "pair-distance+shape+temporal");
  for (Scripted* p : t.parts) EXPECT_EQ(p->evaluations, 4);
}

TEST(CombinedDetector, APartThatWasNotEvaluatedNeverFires) {
  Trio t = make_trio();
  for (Scripted* p : t.parts) p->next = decision(false, false);
  t.parts[2]->next = decision(false, true);  // breaks the Decision contract: ignored
  const CombinedDecision c = t.combined.evaluate(kEmpty);
  EXPECT_FALSE(c.distorted);
  EXPECT_EQ(c.reasons, 0u);
  EXPECT_EQ(c.evaluated, 0u);
}

TEST(CombinedDetector, StatusBecomesDistortedOnlyWhenItFired) {
  CombinedDecision fired;
  fired.distorted = true;
  fired.reasons = 1;
  const CombinedDecision quiet;
  EXPECT_EQ(status(fired, TrackingStatus::Ok), TrackingStatus::Distorted);
  EXPECT_EQ(status(fired, TrackingStatus::OutOfVolume), TrackingStatus::Distorted);
  EXPECT_EQ(status(quiet, TrackingStatus::Ok), TrackingStatus::Ok);
  EXPECT_EQ(status(quiet, TrackingStatus::Missing), TrackingStatus::Missing);
  EXPECT_EQ(status(quiet, TrackingStatus::Invalid), TrackingStatus::Invalid);
  EXPECT_FALSE(is_usable(status(fired, TrackingStatus::Invalid)));

  Trio t = make_trio();
  t.parts[0]->next = decision(true, true);
  EXPECT_EQ(status(t.combined.evaluate(kEmpty), TrackingStatus::Ok), TrackingStatus::Distorted);
}

TEST(CombinedDetector, ResetReachesEveryPart) {
  Trio t = make_trio();
  t.combined.reset();
  t.combined.reset();
  for (Scripted* p : t.parts) EXPECT_EQ(p->resets, 2);
}

TEST(CombinedDetector, HoldsUpToEight) {
  std::vector<std::unique_ptr<Detector>> v;
  std::vector<Scripted*> parts;
  for (int k = 0; k < 8; ++k) {
    auto s = std::make_unique<Scripted>("d" + std::to_string(k));
    s->next = decision(true, k == 7 || k == 0);
    parts.push_back(s.get());
    v.push_back(std::move(s));
  }
  auto c = CombinedDetector::create(std::move(v));
  ASSERT_TRUE(c) << c.error().message;
  const CombinedDecision d = c->evaluate(kEmpty);
  EXPECT_EQ(d.count, 8u);
  EXPECT_EQ(d.reasons, 0x81u);
  EXPECT_EQ(d.evaluated, 0xFFu);
  EXPECT_EQ(c->reasons_text(d), "d0+d7");
}

TEST(CombinedDetector, RejectsBadSets) {
  auto empty = CombinedDetector::create({});
  ASSERT_FALSE(empty);
  EXPECT_EQ(empty.error().message, "no detectors given: need 1 to 8");

  std::vector<std::unique_ptr<Detector>> nine;
  nine.reserve(9);
  for (int k = 0; k < 9; ++k) nine.push_back(std::make_unique<Scripted>("d"));
  auto too_many = CombinedDetector::create(std::move(nine));
  ASSERT_FALSE(too_many);
  EXPECT_EQ(too_many.error().message, "9 detectors given: at most 8");

  std::vector<std::unique_ptr<Detector>> with_null;
  with_null.push_back(std::make_unique<Scripted>("a"));
  with_null.push_back(std::make_unique<Scripted>("b"));
  with_null.push_back(nullptr);
  auto null = CombinedDetector::create(std::move(with_null));
  ASSERT_FALSE(null);
  EXPECT_EQ(null.error().message, "detector 2 is null");
}

// --- Monte-Carlo: the combination of real detectors on distortion-free data --------------------

/// Stand-in for the simulator's distortion-free field-fit residual (~0.001 at 305 mm, r^3).

/// A distortion-free snapshot of the plate at pose (q, c): EM readings with the noise model's
/// Gaussian noise at their ranges, device figures, and the optical pose with its translation
/// perturbed by N(0, optical_sigma^2 I).
std::vector<SensorReading> clean_readings(const Eigen::Quaterniond& q, const Eigen::Vector3d& c,
                                          const NoiseModel& noise, std::mt19937_64& rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  const RigidBody body = plate();
  std::vector<SensorReading> out(2);
  for (std::size_t i = 0; i < 2; ++i) {
    const Eigen::Vector3d p = q * body.p_sensor_in_body_mm[i] + c;
    out[i].valid = true;
    out[i].range_mm = p.norm();
    out[i].p_mm = p + noise.sigma_mm(p.norm()) * Eigen::Vector3d(n(rng), n(rng), n(rng));
    out[i].device_quality = clean_quality(rng, p.norm());
  }
  return out;
}

Pose optical(const Eigen::Quaterniond& q, const Eigen::Vector3d& c, double sigma, std::mt19937_64& rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  return *Pose::from_quaternion(q, c + sigma * Eigen::Vector3d(n(rng), n(rng), n(rng)));
}

struct Parts {
  std::unique_ptr<OpticalCrossCheckDetector> optical;
  std::unique_ptr<TemporalDetector> temporal;
  std::unique_ptr<DeviceQualityDetector> quality;
};

Parts make_parts(double quality_threshold) {
  OpticalCrossCheckOptions oo;
  oo.threshold.false_alarm_rate = 0.01;
  oo.optical_sigma_mm = 0.1;
  TemporalOptions to;
  to.threshold.false_alarm_rate = 0.01;
  to.max_acceleration_mm_s2 = 0.0;  // the paths below have constant velocity
  to.max_speed_mm_s = std::numeric_limits<double>::infinity();
  return Parts{std::move(*OpticalCrossCheckDetector::create(plate(), oo)),
               std::move(*TemporalDetector::create(plate(), to)),
               std::move(*DeviceQualityDetector::create(quality_threshold))};
}

TEST(CombinedDetector, FalseAlarmRateIsAtMostTheSumOfItsParts) {
  const NoiseModel noise;
  std::mt19937_64 rng(91);
  std::uniform_real_distribution<double> range(150.0, 450.0), speed(0.0, 300.0);

  std::normal_distribution<double> gauss(0.0, 1.0);
  const auto random_rotation = [&] {
    return Eigen::Quaterniond(gauss(rng), gauss(rng), gauss(rng), gauss(rng)).normalized();
  };

  // The device-quality threshold, learned at alpha 0.01 from the largest figure of
  // distortion-free snapshots drawn like the ones judged below.
  std::vector<double> train;
  for (int s = 0; s < 20000; ++s) {
    const auto readings = clean_readings(random_rotation(), range(rng) * random_unit(rng), noise, rng);
    train.push_back(std::max(readings[0].device_quality, readings[1].device_quality));
  }
  const double quality_threshold = *DeviceQualityDetector::learn_threshold(train, 0.01);

  Parts twin = make_parts(quality_threshold);  // the same detectors, run on their own
  Parts owned = make_parts(quality_threshold);
  std::vector<std::unique_ptr<Detector>> v;
  v.push_back(std::move(owned.optical));
  v.push_back(std::move(owned.temporal));
  v.push_back(std::move(owned.quality));
  auto combined = CombinedDetector::create(std::move(v));
  ASSERT_TRUE(combined) << combined.error().message;

  // Independent three-snapshot sequences at constant velocity; judged on the third, where
  // every part is evaluated.
  const int samples = 20000;
  std::array<int, 3> part_fired{};
  int fired = 0;
  for (int s = 0; s < samples; ++s) {
    combined->reset();
    twin.temporal->reset();
    const Eigen::Quaterniond q = random_rotation();
    const Eigen::Vector3d c0 = range(rng) * random_unit(rng), v0 = speed(rng) * random_unit(rng);
    CombinedDecision cd;
    std::array<Decision, 3> td;
    for (int j = 0; j < 3; ++j) {
      const double t = 0.025 * j;
      const Eigen::Vector3d c = c0 + v0 * t;
      const auto readings = clean_readings(q, c, noise, rng);
      const BodySnapshot snap{t, readings, optical(q, c, 0.1, rng)};
      cd = combined->evaluate(snap);
      td = {twin.optical->evaluate(snap), twin.temporal->evaluate(snap), twin.quality->evaluate(snap)};
    }
    ASSERT_EQ(cd.evaluated, 0b111u);
    for (std::size_t k = 0; k < 3; ++k) {
      const bool part = (cd.reasons >> k) & 1u;
      ASSERT_EQ(part, td[k].distorted) << "part " << k << " sample " << s;  // deterministic parts
      ASSERT_DOUBLE_EQ(cd.decisions[k].statistic, td[k].statistic);
      part_fired[k] += part ? 1 : 0;
    }
    ASSERT_EQ(cd.distorted, td[0].distorted || td[1].distorted || td[2].distorted);
    fired += cd.distorted ? 1 : 0;
  }
  const auto rate = [&](int count) { return static_cast<double>(count) / samples; };
  const double tol = 4.0 * std::sqrt(0.01 * 0.99 / samples);
  for (std::size_t k = 0; k < 3; ++k) {
    EXPECT_LE(rate(part_fired[k]), 0.01 + 1.5 * tol) << "part " << k;  // 1.5: the learned quantile's spread
  }
  const double sum = rate(part_fired[0]) + rate(part_fired[1]) + rate(part_fired[2]);
  const double largest = rate(*std::max_element(part_fired.begin(), part_fired.end()));
  EXPECT_LE(rate(fired), sum);
  EXPECT_GE(rate(fired), largest);
  EXPECT_LE(rate(fired), 0.03 + 4.0 * std::sqrt(0.03 * 0.97 / samples));
  EXPECT_GT(rate(fired), largest);  // the parts do not all fire together
  std::printf("[ measured ] combined: optical %.4f, temporal %.4f, quality %.4f, sum %.4f, combined %.4f\n",
              rate(part_fired[0]), rate(part_fired[1]), rate(part_fired[2]), sum, rate(fired));
}

TEST(CombinedDetector, DisplacedSensorIsCaughtAndNamed) {
  const NoiseModel noise;
  std::mt19937_64 rng(92);
  Parts owned = make_parts(0.01);
  std::vector<std::unique_ptr<Detector>> v;
  v.push_back(std::move(owned.optical));
  v.push_back(std::move(owned.temporal));
  v.push_back(std::move(owned.quality));
  auto combined = std::move(*CombinedDetector::create(std::move(v)));
  const Eigen::Quaterniond q = Eigen::Quaterniond::Identity();
  const Eigen::Vector3d c(0.0, 150.0, 0.0), vel(100.0, 0.0, 0.0);
  CombinedDecision cd;
  for (int j = 0; j < 3; ++j) {
    const double t = 0.025 * j;
    auto readings = clean_readings(q, c + vel * t, noise, rng);
    for (auto& r : readings) r.device_quality = 0.001;
    if (j == 2) readings[0].p_mm += Eigen::Vector3d(0.0, 0.0, 3.0);  // a distorter moved in
    cd = combined.evaluate(BodySnapshot{t, readings, Pose::from_quaternion(q, c + vel * t).value()});
  }
  EXPECT_TRUE(cd.distorted);
  EXPECT_EQ(cd.reasons, 0b011u);
  EXPECT_EQ(combined.reasons_text(cd), "optical-cross-check+temporal");
  EXPECT_NEAR(cd.decisions[0].error_estimate_mm, 3.0, 0.3);
  EXPECT_EQ(status(cd, TrackingStatus::Ok), TrackingStatus::Distorted);
}

}  // namespace
}  // namespace hybridtrack::detection
