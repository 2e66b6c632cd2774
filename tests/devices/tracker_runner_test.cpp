#include "hybridtrack/devices/drivers/tracker_runner.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <array>
#include <atomic>
#include <mutex>
#include <thread>
#include <vector>

namespace hybridtrack::devices {
namespace {

using std::chrono::milliseconds;

/// A device that gives Ok frames until told to go silent or to fail, and can be made
/// unreachable (connect fails) to test reconnection.
class ScriptedTracker : public Tracker {
 public:
  ScriptedTracker() : Tracker(TrackerOptions{"scripted", 4, Source::Optical, 3, {}}) {}

  std::atomic<bool> silent{false};
  std::atomic<bool> unreachable{false};
  std::atomic<int> connects{0};

  std::span<const std::uint32_t> sensor_ids() const override { return ids_; }

 protected:
  Result<void> do_connect() override {
    ++connects;
    if (unreachable.load()) return fail(ErrorCode::Io, "/dev/fake: no answer");
    return {};
  }
  Result<void> do_configure() override { return {}; }
  Result<void> do_start() override { return {}; }
  Result<void> do_stop() override { return {}; }
  void do_close() override {}
  Result<bool> do_read(std::vector<Sample>& out, milliseconds timeout) override {
    std::this_thread::sleep_for(silent.load() ? timeout : milliseconds(2));
    if (silent.load()) return false;
    for (const std::uint32_t id : ids_) {
      Sample s;
      s.sensor_id = id;
      s.status = TrackingStatus::Ok;
      s.error_mm = 0.3;
      out.push_back(s);
    }
    return true;
  }

 private:
  std::array<std::uint32_t, 2> ids_{10, 11};
};

/// Collects every frame the runner hands out.
struct FrameLog {
  std::mutex mutex;
  std::vector<std::vector<Sample>> frames;
  void add(std::span<const Sample> f) {
    std::lock_guard lock(mutex);
    frames.emplace_back(f.begin(), f.end());
  }
  std::size_t count(TrackingStatus status) {
    std::lock_guard lock(mutex);
    std::size_t n = 0;
    for (const auto& f : frames) {
      for (const Sample& s : f) n += s.status == status ? 1 : 0;
    }
    return n;
  }
};

template <class Pred>
bool wait_for(Pred pred, milliseconds limit = milliseconds(10000)) {
  const auto end = std::chrono::steady_clock::now() + limit;
  while (!pred()) {
    if (std::chrono::steady_clock::now() > end) return false;
    std::this_thread::sleep_for(milliseconds(5));
  }
  return true;
}

TEST(TrackerRunner, StartReportsAnUnreachableDeviceAtOnce) {
  ScriptedTracker tracker;
  tracker.unreachable = true;
  FrameLog log;
  TrackerRunner runner(tracker, [&](std::span<const Sample> f) { log.add(f); });
  auto started = runner.start();
  ASSERT_FALSE(started);
  EXPECT_THAT(started.error().message, ::testing::HasSubstr("/dev/fake: no answer"));
  EXPECT_EQ(tracker.state(), TrackerState::Closed);
}

TEST(TrackerRunner, HandsOutFramesThenInvalidWhileFaultedThenReconnects) {
  ScriptedTracker tracker;
  FrameLog log;
  TrackerRunner runner(
      tracker, [&](std::span<const Sample> f) { log.add(f); },
      TrackerRunnerOptions{milliseconds(20), milliseconds(100)});
  ASSERT_TRUE(runner.start());
  ASSERT_TRUE(wait_for([&] { return log.count(TrackingStatus::Ok) >= 20; }));

  // Silence: Missing frames, then (3 silent reads) a fault; while faulted and unreachable
  // only Invalid frames come, and no Ok sample.
  tracker.unreachable = true;
  tracker.silent = true;
  ASSERT_TRUE(wait_for([&] { return runner.counts().faults == 1; }));
  EXPECT_GE(log.count(TrackingStatus::Missing), 4u);  // 2 sensors x 2 silent reads before the fault
  const std::size_t ok_at_fault = log.count(TrackingStatus::Ok);
  ASSERT_TRUE(wait_for([&] { return tracker.connects.load() >= 3; }));  // it keeps trying
  EXPECT_EQ(log.count(TrackingStatus::Ok), ok_at_fault);
  EXPECT_GT(log.count(TrackingStatus::Invalid), 0u);
  EXPECT_EQ(runner.counts().state, TrackerState::Faulted);
  EXPECT_THAT(runner.counts().last_error, ::testing::HasSubstr("no data in 3 reads"));

  // The device comes back: the runner reconnects and Ok frames flow again.
  tracker.silent = false;
  tracker.unreachable = false;
  ASSERT_TRUE(wait_for([&] { return runner.counts().reconnects == 1; }));
  ASSERT_TRUE(wait_for([&] { return log.count(TrackingStatus::Ok) > ok_at_fault + 10; }));
  runner.stop();
  EXPECT_EQ(tracker.state(), TrackerState::Closed);
  const TrackerRunnerCounts c = runner.counts();
  EXPECT_EQ(c.faults, 1u);
  EXPECT_EQ(c.ok_samples, log.count(TrackingStatus::Ok));
}

}  // namespace
}  // namespace hybridtrack::devices
