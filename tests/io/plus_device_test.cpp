#include "hybridtrack/io/plus_device.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <string>

namespace hybridtrack::io {
namespace {

using ::testing::HasSubstr;

/// Two trackers in one PLUS file: a Polaris (frame "Tracker": Reference, Stylus) and an
/// Aurora (frame "EMTracker": Sensor1), as PlusServer records them. Frame 1 has no
/// Timestamp; in frame 2 the stylus is MISSING.
constexpr char kTwoTrackers[] = R"(ObjectType = Image
NDims = 3
DimSize = 0 0 3
Seq_Frame0000_ReferenceToTrackerTransform = 1 0 0 10 0 1 0 20 0 0 1 30 0 0 0 1
Seq_Frame0000_StylusToTrackerTransform = 0 -1 0 1 1 0 0 2 0 0 1 3 0 0 0 1
Seq_Frame0000_StylusToTrackerTransformStatus = OK
Seq_Frame0000_Sensor1ToEMTrackerTransform = 1 0 0 -5 0 1 0 0 0 0 1 -300 0 0 0 1
Seq_Frame0000_Timestamp = 100.25
Seq_Frame0001_StylusToTrackerTransform = 1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1
Seq_Frame0002_ReferenceToTrackerTransform = 1 0 0 11 0 1 0 20 0 0 1 30 0 0 0 1
Seq_Frame0002_StylusToTrackerTransform = 1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1
Seq_Frame0002_StylusToTrackerTransformStatus = MISSING
Seq_Frame0002_Timestamp = 100.30
ElementDataFile = LOCAL
)";

SequenceFile two_trackers() {
  auto file = parse_sequence(kTwoTrackers, "both.igs.mha");
  EXPECT_TRUE(file) << file.error().message;
  return *file;
}

TEST(PlusDevice, AFrameSelectsItsDevicesTransformsInNameOrder) {
  const SequenceFile file = two_trackers();
  auto optical = plus_device_transforms(file, {"Tracker", {}});
  ASSERT_TRUE(optical) << optical.error().message;
  EXPECT_EQ(*optical, (std::vector<std::string>{"ReferenceToTracker", "StylusToTracker"}));
  auto em = plus_device_transforms(file, {"EMTracker", {}});
  ASSERT_TRUE(em) << em.error().message;
  EXPECT_EQ(*em, (std::vector<std::string>{"Sensor1ToEMTracker"}));
}

TEST(PlusDevice, SamplesCarryTheChannelStatusPoseAndTheFilesClock) {
  const SequenceFile file = two_trackers();
  // Stylus first: it is channel 1.
  auto samples = plus_device_samples(file, {"Tracker", {"StylusToTracker", "ReferenceToTracker"}}, 3, Source::Optical);
  ASSERT_TRUE(samples) << samples.error().message;
  ASSERT_EQ(samples->size(), 4u);  // frames 0 and 2, two tools each; frame 1 has no time
  const Sample& stylus = (*samples)[0];
  EXPECT_EQ(stylus.sensor_id, 1u);
  EXPECT_EQ(stylus.device_id, 3u);
  EXPECT_EQ(stylus.source, Source::Optical);
  EXPECT_EQ(stylus.status, TrackingStatus::Ok);
  EXPECT_EQ(stylus.pose.translation(), Eigen::Vector3d(1, 2, 3));
  EXPECT_LT((stylus.pose.rotation() * Eigen::Vector3d::UnitX() - Eigen::Vector3d::UnitY()).norm(), 1e-12);
  EXPECT_DOUBLE_EQ(stylus.time.host_s, 100.25);
  EXPECT_DOUBLE_EQ(stylus.time.device_s, 100.25);
  EXPECT_FALSE(std::isfinite(stylus.error_mm));
  EXPECT_EQ((*samples)[1].sensor_id, 2u);
  EXPECT_EQ((*samples)[1].pose.translation(), Eigen::Vector3d(10, 20, 30));
  EXPECT_EQ((*samples)[2].status, TrackingStatus::Missing);
  EXPECT_DOUBLE_EQ((*samples)[3].time.host_s, 100.30);
  EXPECT_EQ((*samples)[3].pose.translation(), Eigen::Vector3d(11, 20, 30));
}

TEST(PlusDevice, AnUnknownFrameOrTransformIsNamedWithWhatTheFileHas) {
  const SequenceFile file = two_trackers();
  auto none = plus_device_transforms(file, {"Polaris", {}});
  ASSERT_FALSE(none);
  EXPECT_EQ(none.error().code, ErrorCode::NotFound);
  EXPECT_THAT(none.error().message, HasSubstr("both.igs.mha: no transform '<Tool>ToPolaris' for frame 'Polaris'"));
  EXPECT_THAT(none.error().message, HasSubstr("ReferenceToTracker, Sensor1ToEMTracker, StylusToTracker"));
  auto wrong = plus_device_samples(file, {"Tracker", {"NeedleToTracker"}}, 0, Source::Optical);
  ASSERT_FALSE(wrong);
  EXPECT_THAT(wrong.error().message, HasSubstr("no transform 'NeedleToTracker'"));
}

}  // namespace
}  // namespace hybridtrack::io
