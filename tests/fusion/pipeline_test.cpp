// Pipeline: the fusion thread between device threads and a sink. Run under ThreadSanitizer
// (tsan preset) this is the engine's threading check: producers, the fusion thread and
// readers of latest() and stats() at once.
#include "hybridtrack/fusion/pipeline.hpp"

#include <gtest/gtest.h>

#include <atomic>
#include <cstdint>
#include <thread>
#include <vector>

#include "fusion_test_support.hpp"

namespace hybridtrack::fusion {
namespace {

constexpr std::uint32_t kOptical = 0, kEm = 1;

FusionEngine optical_only_engine() {
  EngineOptions o;
  o.optical_device = kOptical;
  o.em_device = kEm;
  std::vector<ToolDefinition> tools(2);
  tools[0].name = "Stylus";
  tools[1].name = "Reference";
  for (std::size_t k = 0; k < 2; ++k) {
    tools[k].optical = ToolOpticalPart{};
    tools[k].optical->channel = k == 0 ? 5 : 7;
  }
  auto e = FusionEngine::create(tools, field::Calibration{}, o);
  EXPECT_TRUE(e) << e.error().message;
  return std::move(*e);
}

Sample optical(std::uint32_t id, double t_s) {
  Sample s;
  s.device_id = kOptical;
  s.sensor_id = id;
  s.source = Source::Optical;
  s.status = TrackingStatus::Ok;
  s.pose = testing::make_pose(Eigen::Quaterniond::Identity(), Eigen::Vector3d(id, 0.0, 1000.0 + t_s));
  s.time = {t_s, t_s};
  s.error_mm = 0.2;
  return s;
}

TEST(Pipeline, SamplesFromTwoThreadsAreEachConsumedOnceWhileOthersRead) {
  constexpr int kPerThread = 3000;
  std::atomic<std::uint64_t> sink_sets{0}, sink_poses{0};
  std::vector<std::uint32_t> tapped;  // only the fusion thread touches it
  tapped.reserve(std::size_t{2} * kPerThread);
  Pipeline pipeline(optical_only_engine(), 64, [&](std::span<const ToolPose> poses) {
    sink_sets.fetch_add(1, std::memory_order_relaxed);
    sink_poses.fetch_add(poses.size(), std::memory_order_relaxed);
  });
  pipeline.set_sample_tap([&](const Sample& s) { tapped.push_back(s.sensor_id); });
  pipeline.start();

  std::atomic<bool> done{false};
  std::atomic<std::uint64_t> reads{0};
  std::thread reader([&] {
    while (!done.load()) {
      const std::vector<ToolPose> latest = pipeline.latest();
      const PipelineStats stats = pipeline.stats();
      EXPECT_EQ(latest.size(), 2u);
      EXPECT_LE(stats.frames, stats.samples);
      reads.fetch_add(1, std::memory_order_relaxed);
    }
  });
  // One shared clock, so that neither thread's samples fall behind the device's newest.
  std::atomic<std::uint64_t> tick{0};
  const auto produce = [&](std::uint32_t id) {
    for (int i = 0; i < kPerThread; ++i) {
      EXPECT_TRUE(pipeline.push_wait(optical(id, 1e-4 * static_cast<double>(tick.fetch_add(1)))));
    }
  };
  std::thread stylus(produce, 5u), reference(produce, 7u);
  stylus.join();
  reference.join();
  pipeline.stop();
  done.store(true);
  reader.join();

  const PipelineStats stats = pipeline.stats();
  EXPECT_EQ(stats.samples, 2u * kPerThread);  // push_wait drops nothing
  EXPECT_EQ(stats.dropped, 0u);
  ASSERT_EQ(tapped.size(), 2u * kPerThread);  // the tap saw each sample once
  std::size_t per_id[2] = {0, 0};
  for (const std::uint32_t id : tapped) ++per_id[id == 5 ? 0 : 1];
  EXPECT_EQ(per_id[0], static_cast<std::size_t>(kPerThread));
  EXPECT_EQ(per_id[1], static_cast<std::size_t>(kPerThread));
  EXPECT_EQ(sink_sets.load(), stats.frames);
  EXPECT_EQ(sink_poses.load(), 2 * stats.frames);
  EXPECT_GT(stats.frames, 0u);
  EXPECT_FALSE(pipeline.push(optical(5, 1.0)));  // after stop
  const std::vector<ToolPose> latest = pipeline.latest();
  ASSERT_EQ(latest.size(), 2u);
  EXPECT_EQ(latest[0].source, Source::Optical);
}

}  // namespace
}  // namespace hybridtrack::fusion
