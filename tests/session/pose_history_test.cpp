#include "hybridtrack/session/pose_history.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <vector>

#include "support/allocation_probe.hpp"

namespace hybridtrack::session {
namespace {

/// One judged pose of one tool; Ok from the optics with a 1 mm bound unless changed.
JudgedPose history_pose(std::uint32_t tool, double t, double bound_mm = 1.0,
                        TrackingStatus status = TrackingStatus::Ok, std::uint32_t flags = 0,
                        double error_mm = std::numeric_limits<double>::quiet_NaN()) {
  JudgedPose j;
  j.pose.tool = tool;
  j.pose.t_s = t;
  j.pose.status = status;
  j.pose.source = Source::Optical;
  j.pose.error_bound_mm = bound_mm;
  j.pose.flags = flags;
  j.error_mm = error_mm;
  return j;
}

/// Tick k of a 100 Hz stream (exact in binary up to the bucket edges used below).
double tick_s(int k) {
  return static_cast<double>(k) / 100.0 + 0.001;
}

TEST(PoseHistory, ABucketHoldsTheWorstOfItsPoses) {
  PoseHistory history(1, 60.0, 0.05);
  for (int k = 0; k < 100; ++k) {  // 0-1 s
    const double t = tick_s(k);
    const bool bad = k == 52;     // one pose in the bucket [0.50, 0.55)
    history.add(std::vector{bad ? history_pose(0, t, 3.0, TrackingStatus::Uncertain, kFlagOccluded, 0.7)
                                : history_pose(0, t, 1.0, TrackingStatus::Ok, 0, 0.2)});
  }
  const std::vector<HistoryBucket> b = history.buckets(0, -1.0);
  ASSERT_EQ(b.size(), 19u) << "0.00-0.90 closed, 0.95 still filling";
  for (std::size_t i = 0; i < b.size(); ++i) {
    EXPECT_NEAR(b[i].t_s, 0.05 * static_cast<double>(i), 1e-9);
    EXPECT_EQ(b[i].poses, 5);
    EXPECT_EQ(b[i].by_source[static_cast<std::size_t>(Source::Optical)], 5);
  }
  const HistoryBucket& worst = b[10];
  EXPECT_EQ(worst.status, TrackingStatus::Uncertain);
  EXPECT_EQ(worst.ok, 4);
  EXPECT_DOUBLE_EQ(worst.bound_max_mm, 3.0);
  EXPECT_DOUBLE_EQ(worst.error_max_mm, 0.7);
  EXPECT_EQ(worst.flags, static_cast<std::uint32_t>(kFlagOccluded));
  for (std::size_t i = 0; i < b.size(); ++i) {
    if (i == 10) continue;
    EXPECT_EQ(b[i].status, TrackingStatus::Ok) << i;
    EXPECT_EQ(b[i].ok, 5) << i;
    EXPECT_DOUBLE_EQ(b[i].bound_max_mm, 1.0) << i;
    EXPECT_DOUBLE_EQ(b[i].error_max_mm, 0.2) << i;
    EXPECT_EQ(b[i].flags, 0u) << i;
  }
}

TEST(PoseHistory, KeepsTheLastSpanAndReturnsWhatCameAfterATime) {
  PoseHistory history(2, 1.0, 0.1);  // 10 buckets per tool
  for (int k = 0; k < 300; ++k) {    // 0-3 s
    const double t = tick_s(k);
    history.add(std::vector{history_pose(0, t), history_pose(1, t, 1.5)});
  }
  for (std::size_t tool = 0; tool < 2; ++tool) {
    const std::vector<HistoryBucket> all = history.buckets(tool, -1.0);
    ASSERT_EQ(all.size(), 10u);
    EXPECT_NEAR(all.front().t_s, 1.9, 1e-9);
    EXPECT_NEAR(all.back().t_s, 2.8, 1e-9) << "2.9 is still filling";
  }
  EXPECT_DOUBLE_EQ(history.buckets(1, -1.0).front().bound_max_mm, 1.5);
  const std::vector<HistoryBucket> newer = history.buckets(0, 2.55);
  ASSERT_EQ(newer.size(), 3u);
  EXPECT_NEAR(newer[0].t_s, 2.6, 1e-9);
  EXPECT_TRUE(history.buckets(0, 2.85).empty());
  EXPECT_TRUE(history.buckets(2, -1.0).empty()) << "no such tool";
}

TEST(PoseHistory, MissingPosesHaveAnInfiniteBoundAndNoTruthLeavesTheErrorUnknown) {
  PoseHistory history(1, 60.0, 0.05);
  JudgedPose missing = history_pose(0, 0.01, std::numeric_limits<double>::infinity(), TrackingStatus::Missing);
  missing.pose.source = Source::None;
  history.add(std::vector{missing});
  history.add(std::vector{history_pose(0, 0.02)});
  history.add(std::vector{history_pose(0, 0.06)});
  const std::vector<HistoryBucket> b = history.buckets(0, -1.0);
  ASSERT_EQ(b.size(), 1u);
  EXPECT_TRUE(std::isinf(b[0].bound_max_mm));
  EXPECT_TRUE(std::isnan(b[0].error_max_mm));
  EXPECT_EQ(b[0].status, TrackingStatus::Missing);
  EXPECT_EQ(b[0].by_source[static_cast<std::size_t>(Source::None)], 1);
}

TEST(PoseHistory, AClockThatStepsBackJoinsTheOpenBucket) {
  PoseHistory history(1, 60.0, 0.05);
  history.add(std::vector{history_pose(0, 0.26)});
  history.add(std::vector{history_pose(0, 0.12, 2.5)});  // earlier than the open bucket
  history.add(std::vector{history_pose(0, 0.31)});
  const std::vector<HistoryBucket> b = history.buckets(0, -1.0);
  ASSERT_EQ(b.size(), 1u);
  EXPECT_NEAR(b[0].t_s, 0.25, 1e-9);
  EXPECT_EQ(b[0].poses, 2);
  EXPECT_DOUBLE_EQ(b[0].bound_max_mm, 2.5);
}

TEST(PoseHistory, EventsMarkWhenAndWhyAPoseStoppedBeingOk) {
  PoseHistory history(2, 60.0, 0.05);
  // Tool 1 starts not Ok (nothing fused yet): an event without an edge before it.
  history.add(std::vector{history_pose(0, 1.0), history_pose(1, 1.0, 2.4, TrackingStatus::Uncertain)});
  history.add(std::vector{history_pose(0, 1.1), history_pose(1, 1.1)});
  // Tool 0 occluded, still Ok on EM; then its EM distorted and not Ok; then all well.
  history.add(std::vector{history_pose(0, 1.2, 1.4, TrackingStatus::Ok, kFlagOccluded), history_pose(1, 1.2)});
  history.add(std::vector{history_pose(0, 1.3, 1.4, TrackingStatus::Ok, kFlagOccluded), history_pose(1, 1.3)});
  history.add(std::vector{
      history_pose(0, 1.4, 2.0, TrackingStatus::Distorted, kFlagOccluded | kFlagEmDistorted), history_pose(1, 1.4)});
  history.add(std::vector{history_pose(0, 1.5), history_pose(1, 1.5)});

  const std::vector<HistoryEvent> e = history.events(-1.0);
  ASSERT_EQ(e.size(), 8u);
  const auto expect = [&](std::size_t i, double t, std::uint32_t tool, HistoryEventKind kind) {
    EXPECT_DOUBLE_EQ(e[i].t_s, t) << i;
    EXPECT_EQ(e[i].tool, tool) << i;
    EXPECT_EQ(e[i].kind, kind) << i << ": " << to_string(e[i].kind);
  };
  expect(0, 1.0, 1, HistoryEventKind::NotOk);
  EXPECT_EQ(e[0].status, TrackingStatus::Uncertain);
  expect(1, 1.1, 1, HistoryEventKind::Ok);
  expect(2, 1.2, 0, HistoryEventKind::Occluded);
  expect(3, 1.4, 0, HistoryEventKind::NotOk);
  EXPECT_EQ(e[3].status, TrackingStatus::Distorted);
  EXPECT_EQ(e[3].flags, static_cast<std::uint32_t>(kFlagOccluded | kFlagEmDistorted)) << "the reason";
  expect(4, 1.4, 0, HistoryEventKind::EmDistorted);
  expect(5, 1.5, 0, HistoryEventKind::Ok);
  expect(6, 1.5, 0, HistoryEventKind::Seen);
  expect(7, 1.5, 0, HistoryEventKind::EmUndistorted);
  EXPECT_EQ(history.events(1.45).size(), 3u);
}

TEST(PoseHistory, EventsBeyondTheirCapacityDropTheOldestAndAreCounted) {
  PoseHistory history(1, 60.0, 0.05, 4);
  for (int k = 0; k < 10; ++k) {
    const double t = 0.1 * static_cast<double>(k);
    history.add(std::vector{history_pose(0, t, 1.0, k % 2 == 0 ? TrackingStatus::Ok : TrackingStatus::Uncertain)});
  }
  const std::vector<HistoryEvent> e = history.events(-1.0);
  ASSERT_EQ(e.size(), 4u);
  EXPECT_NEAR(e.front().t_s, 0.6, 1e-9);
  EXPECT_NEAR(e.back().t_s, 0.9, 1e-9);
  EXPECT_EQ(history.events_dropped(), 5u) << "9 edges, 4 kept";
}

TEST(PoseHistory, AddingAPoseSetAllocatesNothing) {
  PoseHistory history(3, 60.0, 0.05);
  std::vector<JudgedPose> set = {history_pose(0, 0.0), history_pose(1, 0.0), history_pose(2, 0.0)};
  history.add(set);
  const long before = testing::allocations.load();
  for (int k = 1; k < 20000; ++k) {  // 200 s: the rings wrap, events are made
    for (JudgedPose& j : set) {
      j.pose.t_s = tick_s(k);
      j.pose.status = k % 500 < 20 ? TrackingStatus::Uncertain : TrackingStatus::Ok;
    }
    history.add(set);
  }
  EXPECT_EQ(testing::allocations.load() - before, 0);
  EXPECT_EQ(history.buckets(0, -1.0).size(), 1200u);
}

}  // namespace
}  // namespace hybridtrack::session
