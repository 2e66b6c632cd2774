#include "hybridtrack/detection/device_quality_detector.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <random>
#include <string>
#include <vector>

#include "detection_fixtures.hpp"

namespace hybridtrack::detection {
namespace {

using hybridtrack::detection::testing::clean_quality;

std::unique_ptr<DeviceQualityDetector> make(double threshold) {
  auto r = DeviceQualityDetector::create(threshold);
  EXPECT_TRUE(r) << r.error().message;
  return std::move(*r);
}

SensorReading reading(bool valid, double quality) {
  SensorReading r;
  r.valid = valid;
  r.p_mm = Eigen::Vector3d(0.0, 300.0, 0.0);
  r.range_mm = 300.0;
  r.device_quality = quality;
  return r;
}

Decision judge(DeviceQualityDetector& det, const std::vector<SensorReading>& readings) {
  return det.evaluate(BodySnapshot{0.0, readings, std::nullopt});
}

std::string learn_error(std::span<const double> samples, double alpha) {
  auto r = DeviceQualityDetector::learn_threshold(samples, alpha);
  return r ? std::string("learned") : r.error().message;
}

/// A stand-in for the simulator's distortion-free field-fit residual: relative field noise
/// grows as r^3 (~0.001 at 305 mm), times a chi-like spread.

/// Readings of a two-sensor body, each sensor at a random range in [150, 450] mm.
std::vector<SensorReading> clean_snapshot(std::mt19937_64& rng) {
  std::uniform_real_distribution<double> range(150.0, 450.0);
  std::vector<SensorReading> out;
  out.reserve(2);
  for (int i = 0; i < 2; ++i) out.push_back(reading(true, clean_quality(rng, range(rng))));
  return out;
}

TEST(DeviceQuality, NameAndUnit) {
  auto det = make(0.01);
  EXPECT_EQ(det->name(), "device-quality");
  EXPECT_EQ(det->unit(), "");
  EXPECT_DOUBLE_EQ(det->threshold(), 0.01);
}

TEST(DeviceQuality, StatisticIsTheLargestFiniteFigureOfTheValidSensors) {
  auto det = make(0.02);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  Decision d = judge(
      *det, {reading(true, 0.004), reading(true, 0.011), reading(false, 0.5), reading(true, nan), reading(true, inf)});
  EXPECT_TRUE(d.evaluated);
  EXPECT_DOUBLE_EQ(d.statistic, 0.011);
  EXPECT_DOUBLE_EQ(d.threshold, 0.02);
  EXPECT_FALSE(d.distorted);
  EXPECT_TRUE(std::isnan(d.error_estimate_mm));

  d = judge(*det, {reading(true, 0.004), reading(true, 0.035)});  // the steel rod near a sensor
  EXPECT_TRUE(d.distorted);
  EXPECT_DOUBLE_EQ(d.statistic, 0.035);

  d = judge(*det, {reading(true, 0.02)});  // equal is not above
  EXPECT_TRUE(d.evaluated);
  EXPECT_FALSE(d.distorted);
}

TEST(DeviceQuality, NotEvaluatedWithoutAFigure) {
  auto det = make(0.02);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  Decision d = judge(*det, {reading(true, nan), reading(true, nan)});
  EXPECT_FALSE(d.evaluated);
  EXPECT_FALSE(d.distorted);
  EXPECT_TRUE(std::isnan(d.statistic));
  d = judge(*det, {reading(false, 0.9)});  // only an invalid sensor has one
  EXPECT_FALSE(d.evaluated);
  EXPECT_FALSE(d.distorted);
  d = judge(*det, {});
  EXPECT_FALSE(d.evaluated);
}

TEST(DeviceQuality, LearnsTheNearestRankQuantile) {
  std::vector<double> v(1000);
  std::iota(v.begin(), v.end(), 1.0);  // 1 .. 1000
  std::mt19937_64 rng(5);
  std::shuffle(v.begin(), v.end(), rng);
  auto t = DeviceQualityDetector::learn_threshold(v, 0.01);
  ASSERT_TRUE(t) << t.error().message;
  EXPECT_DOUBLE_EQ(*t, 990.0);  // 10 samples (991 .. 1000) above: exactly alpha n
  t = DeviceQualityDetector::learn_threshold(v, 0.05);
  ASSERT_TRUE(t);
  EXPECT_DOUBLE_EQ(*t, 950.0);

  std::vector<double> w(1234);
  std::iota(w.begin(), w.end(), 1.0);
  t = DeviceQualityDetector::learn_threshold(w, 0.01);
  ASSERT_TRUE(t);
  EXPECT_DOUBLE_EQ(*t, 1222.0);  // ceil(0.99 * 1234) = 1222: 12 above, 12 <= 12.34

  // Ties: a device that mostly reports 0.
  std::vector<double> z(1000, 0.0);
  z[0] = 5.0;
  t = DeviceQualityDetector::learn_threshold(z, 0.01);
  ASSERT_TRUE(t);
  EXPECT_DOUBLE_EQ(*t, 0.0);
}

TEST(DeviceQuality, LearningRefusesTooFewOrNonFiniteSamples) {
  std::vector<double> v(999, 0.001);
  EXPECT_EQ(learn_error(v, 0.01),
            "999 distortion-free samples are too few for false_alarm_rate 0.01: need at least 1000 (10 / rate)");
  v.push_back(0.001);
  EXPECT_EQ(learn_error(v, 0.01), "learned");
  EXPECT_NE(learn_error(std::span<const double>(v).first(199), 0.05).find("need at least 200"), std::string::npos);
  EXPECT_EQ(learn_error(std::span<const double>(v).first(200), 0.05), "learned");
  EXPECT_NE(learn_error({}, 0.5).find("0 distortion-free samples"), std::string::npos);

  v[17] = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(learn_error(v, 0.01), "distortion-free sample 17 is nan; all must be finite");
  v[17] = 0.001;
  v[400] = std::numeric_limits<double>::infinity();
  EXPECT_EQ(learn_error(v, 0.01), "distortion-free sample 400 is inf; all must be finite");

  EXPECT_EQ(learn_error(v, 1.5), "false_alarm_rate 1.5 is outside (0, 1)");
  EXPECT_EQ(learn_error(v, 0.0), "false_alarm_rate 0 is outside (0, 1)");
  EXPECT_NE(learn_error(v, std::numeric_limits<double>::quiet_NaN()).find("false_alarm_rate nan"), std::string::npos);
}

TEST(DeviceQuality, RejectsANonFiniteThreshold) {
  auto r = DeviceQualityDetector::create(std::numeric_limits<double>::quiet_NaN());
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().message, "device-quality threshold nan must be finite");
  EXPECT_FALSE(DeviceQualityDetector::create(std::numeric_limits<double>::infinity()));
}

TEST(DeviceQuality, LearnedThresholdFiresAtTheConfiguredRateOnFreshData) {
  // Learn from 20,000 snapshots' largest figures, judge 20,000 fresh ones. The rate's spread
  // is the binomial one of the test set plus that of the learned quantile (about the same).
  std::mt19937_64 rng(77);
  const int n = 20000;
  const double alpha = 0.01;
  std::vector<double> train;
  for (int s = 0; s < n; ++s) {
    const auto snap = clean_snapshot(rng);
    train.push_back(std::max(snap[0].device_quality, snap[1].device_quality));
  }
  auto t = DeviceQualityDetector::learn_threshold(train, alpha);
  ASSERT_TRUE(t) << t.error().message;
  auto det = make(*t);
  int fired = 0;
  for (int s = 0; s < n; ++s) fired += judge(*det, clean_snapshot(rng)).distorted ? 1 : 0;
  const double rate = static_cast<double>(fired) / n;
  const double tol = 4.0 * std::sqrt(2.0 * alpha * (1.0 - alpha) / n);
  EXPECT_NEAR(rate, alpha, tol);
  std::printf("[ measured ] device-quality learned threshold %.5f, fresh-data rate %.4f\n", *t, rate);

  // Learned per sensor instead, the per-snapshot rate of a two-sensor body is ~2 alpha.
  std::vector<double> per_sensor;
  for (int s = 0; s < n; ++s) {
    for (const auto& r : clean_snapshot(rng)) per_sensor.push_back(r.device_quality);
  }
  auto det_sensor = make(*DeviceQualityDetector::learn_threshold(per_sensor, alpha));
  fired = 0;
  for (int s = 0; s < n; ++s) fired += judge(*det_sensor, clean_snapshot(rng)).distorted ? 1 : 0;
  const double rate_sensor = static_cast<double>(fired) / n;
  const double expected = 1.0 - (1.0 - alpha) * (1.0 - alpha);
  EXPECT_NEAR(rate_sensor, expected, 4.0 * std::sqrt(2.0 * expected * (1.0 - expected) / n));
}

TEST(DeviceQuality, DistortedFigureFires) {
  // A steel rod 70 mm from a sensor at 305 mm leaves a residual of ~0.035 in the simulator,
  // far above the distortion-free 99 % quantile (~0.005 here).
  std::mt19937_64 rng(78);
  std::vector<double> train;
  for (int s = 0; s < 2000; ++s) {
    const auto snap = clean_snapshot(rng);
    train.push_back(std::max(snap[0].device_quality, snap[1].device_quality));
  }
  auto det = make(*DeviceQualityDetector::learn_threshold(train, 0.01));
  EXPECT_LT(det->threshold(), 0.01);
  for (int s = 0; s < 1000; ++s) {
    auto snap = clean_snapshot(rng);
    snap[static_cast<std::size_t>(s % 2)].device_quality = 0.035;
    EXPECT_TRUE(judge(*det, snap).distorted);
  }
}

}  // namespace
}  // namespace hybridtrack::detection
