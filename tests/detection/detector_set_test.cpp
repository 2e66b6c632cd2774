#include "hybridtrack/detection/detector_set.hpp"

#include <gtest/gtest.h>

#include "detection_fixtures.hpp"

namespace hybridtrack::detection {
namespace {

using hybridtrack::detection::testing::stylus;

TEST(DetectorSet, BuildsTheChosenDetectorsInNameOrder) {
  DetectorSetOptions o;
  o.detectors = (1u << 4) | (1u << 1) | (1u << 0);  // temporal, shape, pair-distance
  auto set = make_detector_set(stylus(), o);
  ASSERT_TRUE(set) << set.error().message;
  ASSERT_EQ(set->size(), 3u);
  EXPECT_EQ(set->detector(0).name(), "pair-distance");
  EXPECT_EQ(set->detector(1).name(), "shape");
  EXPECT_EQ(set->detector(2).name(), "temporal");
  for (std::size_t k = 0; k < kDetectorCount; ++k) EXPECT_EQ(detector_index(kDetectorNames[k]), k);
  EXPECT_EQ(detector_index("magnetometer"), kDetectorCount);
}

TEST(DetectorSet, AFixedThresholdReachesEveryMillimetreDetector) {
  DetectorSetOptions o;
  o.detectors = (1u << 0) | (1u << 1);
  o.fixed_threshold_mm = 1.5;
  auto set = make_detector_set(stylus(), o);
  ASSERT_TRUE(set);
  std::vector<SensorReading> readings(3);
  for (std::size_t i = 0; i < 3; ++i) {
    readings[i].valid = true;
    readings[i].p_mm = stylus().p_sensor_in_body_mm[i];
  }
  const CombinedDecision d = set->evaluate(BodySnapshot{0.0, readings, std::nullopt});
  EXPECT_EQ(d.decisions[0].threshold, 1.5);
  EXPECT_EQ(d.decisions[1].threshold, 1.5);
}

TEST(DetectorSet, FailuresNameTheDetectorAndTheBody) {
  DetectorSetOptions o;
  auto none = make_detector_set(stylus(), o);
  ASSERT_FALSE(none);
  EXPECT_NE(none.error().message.find("no chosen detector"), std::string::npos);
  o.detectors = 1u << 3;  // device-quality without a threshold
  auto quality = make_detector_set(stylus(), o);
  ASSERT_FALSE(quality);
  EXPECT_NE(quality.error().message.find("device-quality on Stylus"), std::string::npos) << quality.error().message;
  RigidBody two = stylus();
  two.sensors.pop_back();
  two.p_sensor_in_body_mm.pop_back();
  o.detectors = 1u << 1;  // shape needs three sensors
  auto shape = make_detector_set(two, o);
  ASSERT_FALSE(shape);
  EXPECT_NE(shape.error().message.find("shape on Stylus"), std::string::npos) << shape.error().message;
}

}  // namespace
}  // namespace hybridtrack::detection
