#include "hybridtrack/devices/drivers/tracker.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <array>
#include <limits>

namespace hybridtrack::devices {
namespace {

using std::chrono::milliseconds;
using ::testing::HasSubstr;

/// A driver whose hooks do what the test says and count their calls.
class FakeTracker : public Tracker {
 public:
  explicit FakeTracker(double* clock, std::size_t silent_limit = 3)
      : Tracker(TrackerOptions{"fake", 7, Source::Em, silent_limit, [clock] { return *clock; }}) {}

  Result<void> connect_result = {};
  Result<void> configure_result = {};
  Result<void> start_result = {};
  Result<void> stop_result = {};
  /// What the next reads give: a frame (true), nothing (false) or an error.
  Result<bool> read_result = true;
  Sample frame_sample;
  int connects = 0, configures = 0, starts = 0, stops = 0, closes = 0, reads = 0;

 protected:
  Result<void> do_connect() override {
    ++connects;
    return connect_result;
  }
  Result<void> do_configure() override {
    ++configures;
    return configure_result;
  }
  Result<void> do_start() override {
    ++starts;
    return start_result;
  }
  Result<void> do_stop() override {
    ++stops;
    return stop_result;
  }
  void do_close() override { ++closes; }
  Result<bool> do_read(std::vector<Sample>& out, milliseconds) override {
    ++reads;
    if (read_result && *read_result) {
      for (const std::uint32_t id : ids_) {
        Sample s = frame_sample;
        s.sensor_id = id;
        out.push_back(s);
      }
    }
    return read_result;
  }
  std::span<const std::uint32_t> sensor_ids() const override { return ids_; }

 private:
  std::array<std::uint32_t, 2> ids_{3, 5};
};

Sample good_sample() {
  Sample s;
  s.status = TrackingStatus::Ok;
  s.pose = *Pose::from_quaternion(Eigen::Quaterniond::Identity(), Eigen::Vector3d(1, 2, 3));
  s.error_mm = 0.5;
  s.time.device_s = 12.5;
  return s;
}

void expect_all(const std::vector<Sample>& out, TrackingStatus status, double host_s) {
  ASSERT_EQ(out.size(), 2u);
  for (const Sample& s : out) {
    EXPECT_EQ(s.status, status);
    EXPECT_EQ(s.device_id, 7u);
    EXPECT_EQ(s.source, Source::Em);
    EXPECT_EQ(s.time.host_s, host_s);
  }
  EXPECT_EQ(out[0].sensor_id, 3u);
  EXPECT_EQ(out[1].sensor_id, 5u);
}

TEST(Tracker, GoesThroughItsLifecycle) {
  double clock = 100.0;
  FakeTracker t(&clock);
  t.frame_sample = good_sample();
  EXPECT_EQ(t.state(), TrackerState::Closed);
  ASSERT_TRUE(t.open());
  EXPECT_EQ(t.state(), TrackerState::Configured);
  EXPECT_EQ(t.connects, 1);
  EXPECT_EQ(t.configures, 1);
  ASSERT_TRUE(t.start());
  EXPECT_EQ(t.state(), TrackerState::Tracking);
  std::vector<Sample> out;
  ASSERT_TRUE(t.read(out, milliseconds(10)));
  expect_all(out, TrackingStatus::Ok, 100.0);
  EXPECT_EQ(out[0].time.device_s, 12.5);  // the driver's device time is kept
  ASSERT_TRUE(t.stop());
  EXPECT_EQ(t.state(), TrackerState::Configured);
  t.close();
  EXPECT_EQ(t.state(), TrackerState::Closed);
  EXPECT_EQ(t.closes, 1);
  t.close();  // closing a closed tracker runs no hook
  EXPECT_EQ(t.closes, 1);
}

TEST(Tracker, RequestsNotAllowedInTheStateAreRefusedAndNotActedOn) {
  double clock = 0.0;
  FakeTracker t(&clock);
  std::vector<Sample> out;
  const auto refused = [&](const Result<void>& r, const char* request) {
    ASSERT_FALSE(r);
    EXPECT_EQ(r.error().code, ErrorCode::InvalidArgument);
    EXPECT_THAT(r.error().message, HasSubstr(std::string("tracker 'fake': ") + request + ": not allowed while"));
  };
  refused(t.start(), "start");
  refused(t.stop(), "stop");
  refused(t.read(out, milliseconds(1)), "read");
  EXPECT_TRUE(out.empty());
  EXPECT_EQ(t.starts + t.stops + t.reads, 0);
  EXPECT_EQ(t.state(), TrackerState::Closed);
  ASSERT_TRUE(t.open());
  refused(t.open(), "open");
  refused(t.stop(), "stop");
  EXPECT_EQ(t.connects, 1);
  ASSERT_TRUE(t.start());
  refused(t.start(), "start");
  EXPECT_EQ(t.starts, 1);
  EXPECT_EQ(t.state(), TrackerState::Tracking);
}

TEST(Tracker, AFailedConnectLeavesItFaultedAndOpenReconnects) {
  double clock = 0.0;
  FakeTracker t(&clock);
  t.connect_result = fail(ErrorCode::Io, "/dev/ttyUSB0: cannot open: No such file or directory");
  const Result<void> r = t.open();
  ASSERT_FALSE(r);
  EXPECT_EQ(t.state(), TrackerState::Faulted);
  EXPECT_THAT(r.error().message, HasSubstr("tracker 'fake': connect: /dev/ttyUSB0: cannot open"));
  EXPECT_EQ(t.configures, 0);
  ASSERT_TRUE(t.fault());
  t.connect_result = {};
  ASSERT_TRUE(t.open());  // from Faulted: the link is closed first, then reconnected
  EXPECT_EQ(t.closes, 1);
  EXPECT_EQ(t.state(), TrackerState::Configured);
  EXPECT_FALSE(t.fault());
}

TEST(Tracker, AFailedReadGivesInvalidSamplesAndStaysFaulted) {
  double clock = 5.0;
  FakeTracker t(&clock);
  t.frame_sample = good_sample();
  ASSERT_TRUE(t.open());
  ASSERT_TRUE(t.start());
  t.read_result = fail(ErrorCode::Io, "bad CRC in BX reply");
  std::vector<Sample> out;
  const Result<void> r = t.read(out, milliseconds(10));
  ASSERT_FALSE(r);
  EXPECT_THAT(r.error().message, HasSubstr("read: bad CRC"));
  EXPECT_EQ(t.state(), TrackerState::Faulted);
  expect_all(out, TrackingStatus::Invalid, 5.0);
  // Faulted: every read is Invalid samples and the error, the driver is not asked.
  t.read_result = true;
  clock = 6.0;
  ASSERT_FALSE(t.read(out, milliseconds(10)));
  expect_all(out, TrackingStatus::Invalid, 6.0);
  EXPECT_EQ(t.reads, 1);
}

TEST(Tracker, SilenceGivesMissingSamplesThenAFault) {
  double clock = 1.0;
  FakeTracker t(&clock, 3);
  t.frame_sample = good_sample();
  ASSERT_TRUE(t.open());
  ASSERT_TRUE(t.start());
  std::vector<Sample> out;
  t.read_result = false;
  for (int k = 0; k < 2; ++k) {
    ASSERT_TRUE(t.read(out, milliseconds(20)));
    expect_all(out, TrackingStatus::Missing, 1.0);
  }
  // A frame in between resets the count.
  t.read_result = true;
  ASSERT_TRUE(t.read(out, milliseconds(20)));
  expect_all(out, TrackingStatus::Ok, 1.0);
  t.read_result = false;
  ASSERT_TRUE(t.read(out, milliseconds(20)));
  ASSERT_TRUE(t.read(out, milliseconds(20)));
  const Result<void> r = t.read(out, milliseconds(20));
  ASSERT_FALSE(r);
  EXPECT_THAT(r.error().message, HasSubstr("no data in 3 reads of 20 ms in a row"));
  EXPECT_EQ(t.state(), TrackerState::Faulted);
  expect_all(out, TrackingStatus::Invalid, 1.0);
}

TEST(Tracker, NonFiniteSamplesFromTheDriverAreNeverOk) {
  double clock = 2.0;
  FakeTracker t(&clock);
  ASSERT_TRUE(t.open());
  ASSERT_TRUE(t.start());
  std::vector<Sample> out;
  t.frame_sample = good_sample();
  t.frame_sample.time.device_s = std::numeric_limits<double>::infinity();
  ASSERT_TRUE(t.read(out, milliseconds(1)));
  expect_all(out, TrackingStatus::Invalid, 2.0);
  t.frame_sample = good_sample();
  t.frame_sample.error_mm = std::numeric_limits<double>::quiet_NaN();
  ASSERT_TRUE(t.read(out, milliseconds(1)));
  expect_all(out, TrackingStatus::Invalid, 2.0);
  // No device time from the driver: the host time stands in.
  t.frame_sample = good_sample();
  t.frame_sample.time.device_s = 0.0;
  ASSERT_TRUE(t.read(out, milliseconds(1)));
  expect_all(out, TrackingStatus::Ok, 2.0);
  EXPECT_EQ(out[0].time.device_s, 2.0);
}

TEST(Tracker, FailedStartAndStopFault) {
  double clock = 0.0;
  FakeTracker t(&clock);
  ASSERT_TRUE(t.open());
  t.start_result = fail(ErrorCode::Io, "TSTART: ERROR0C");
  ASSERT_FALSE(t.start());
  EXPECT_EQ(t.state(), TrackerState::Faulted);
  t.start_result = {};
  ASSERT_TRUE(t.open());
  ASSERT_TRUE(t.start());
  t.stop_result = fail(ErrorCode::Io, "TSTOP: no reply");
  ASSERT_FALSE(t.stop());
  EXPECT_EQ(t.state(), TrackerState::Faulted);
}

}  // namespace
}  // namespace hybridtrack::devices
