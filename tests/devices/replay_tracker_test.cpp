#include "hybridtrack/devices/drivers/replay_tracker.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

namespace hybridtrack::devices {
namespace {

using std::chrono::milliseconds;

Sample recorded(std::uint32_t sensor, double host_s, TrackingStatus status, double x) {
  Sample s;
  s.device_id = 9;
  s.sensor_id = sensor;
  s.source = Source::Em;
  s.status = status;
  s.pose = *Pose::from_quaternion(Eigen::Quaterniond::Identity(), Eigen::Vector3d(x, 0, 0));
  s.time = {host_s - 0.001, host_s};
  s.error_mm = 1.5;
  s.device_quality = 0.01;
  return s;
}

TEST(ReplayTracker, HandsOutTheRecordedFramesAtTheirShiftedHostTimes) {
  double clock = 0.0;
  ReplayTrackerOptions options;
  options.tracker = TrackerOptions{"replay em", 1, Source::Em, 5, [&] { return clock; }};
  options.t0_s = 100.0;
  options.speed = 1.0;
  std::vector<Sample> samples{
      recorded(2, 100.0, TrackingStatus::Ok, 1.0), recorded(1, 100.0, TrackingStatus::Missing, 0.0),
      recorded(2, 100.05, TrackingStatus::Ok, 2.0), recorded(1, 100.05, TrackingStatus::Ok, 3.0)};
  auto tracker = ReplayTracker::create(samples, options);
  ASSERT_TRUE(tracker) << tracker.error().message;
  ASSERT_TRUE((*tracker)->open());
  ASSERT_TRUE((*tracker)->start());
  EXPECT_THAT(std::vector<std::uint32_t>((*tracker)->sensor_ids().begin(), (*tracker)->sensor_ids().end()),
              ::testing::ElementsAre(1u, 2u));

  std::vector<Sample> frame;
  ASSERT_TRUE((*tracker)->read(frame, milliseconds(100)));
  ASSERT_EQ(frame.size(), 2u);
  EXPECT_EQ(frame[0].sensor_id, 2u);
  EXPECT_EQ(frame[0].status, TrackingStatus::Ok);
  EXPECT_EQ(frame[0].device_id, 1u);  // the session's id, not the recorded 9
  EXPECT_DOUBLE_EQ(frame[0].time.host_s, 0.0);
  EXPECT_NEAR(frame[0].time.device_s, -0.001, 1e-12);
  EXPECT_EQ(frame[1].status, TrackingStatus::Missing);  // kept as recorded

  // The next frame is due 50 ms later in session time: at clock 0 it is not handed out.
  ASSERT_TRUE((*tracker)->read(frame, milliseconds(10)));
  EXPECT_TRUE(frame.empty());
  clock = 0.05;
  ASSERT_TRUE((*tracker)->read(frame, milliseconds(10)));
  ASSERT_EQ(frame.size(), 2u);
  EXPECT_DOUBLE_EQ(frame[1].pose.translation().x(), 3.0);
  EXPECT_NEAR(frame[1].time.host_s, 0.05, 1e-12);

  // After the end the device is silent: Missing frames, never a repeated pose.
  ASSERT_TRUE((*tracker)->read(frame, milliseconds(1)));
  ASSERT_EQ(frame.size(), 2u);
  for (const Sample& s : frame) EXPECT_EQ(s.status, TrackingStatus::Missing);
  EXPECT_EQ((*tracker)->frames_read(), 2u);
}

TEST(ReplayTracker, RefusesBadInputNamingIt) {
  ReplayTrackerOptions options;
  options.tracker.name = "r";
  options.tracker.clock = [] { return 0.0; };
  EXPECT_THAT(ReplayTracker::create({}, options).error().message, ::testing::HasSubstr("no samples"));
  auto back = ReplayTracker::create({recorded(1, 5.0, TrackingStatus::Ok, 0), recorded(1, 4.0, TrackingStatus::Ok, 0)},
                                    options);
  ASSERT_FALSE(back);
  EXPECT_THAT(back.error().message, ::testing::HasSubstr("sample 1 has host time 4"));
  options.speed = 0.0;
  EXPECT_THAT(ReplayTracker::create({recorded(1, 5.0, TrackingStatus::Ok, 0)}, options).error().message,
              ::testing::HasSubstr("speed must be > 0, got 0"));
}

}  // namespace
}  // namespace hybridtrack::devices
