// receive_jitter_s: the host times' scatter about a device's regular frame clock, known
// answers for uniform jitter, dropped frames, several sensors and too short a record.
#include "hybridtrack/session/receive_jitter.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

namespace hybridtrack::session {
namespace {

/// `frames` frames at `rate_hz`, each of `sensors` samples stamped on arrival with a delay
/// of 10 ms plus U(0, `jitter_width_s`); every `drop_every`-th frame is lost (0: none).
std::vector<Sample> frames(std::size_t count, double rate_hz, double jitter_width_s, std::size_t sensors = 1,
                           std::size_t drop_every = 0) {
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> delay(0.0, jitter_width_s);
  std::vector<Sample> out;
  for (std::size_t k = 0; k < count; ++k) {
    if (drop_every != 0 && k % drop_every == drop_every - 1) continue;
    const double host = static_cast<double>(k) / rate_hz + 0.010 + delay(rng);
    for (std::size_t s = 0; s < sensors; ++s) {
      Sample sample;
      sample.sensor_id = static_cast<std::uint32_t>(s + 1);
      sample.time.device_s = static_cast<double>(k) / rate_hz;
      sample.time.host_s = host;
      out.push_back(sample);
    }
  }
  return out;
}

TEST(ReceiveJitter, UniformJitterComesOutNearItsStandardDeviation) {
  // U(0, 3 ms): sd 0.87 ms; the MAD estimate of a triangular interval law reads 6 % high.
  const field::DeviceFigure f = receive_jitter_s(frames(6000, 60.0, 0.003));
  ASSERT_TRUE(f.measured);
  EXPECT_NEAR(f.value, 0.003 / std::sqrt(12.0), 0.1e-3);
  EXPECT_EQ(f.samples, 5999u);
}

TEST(ReceiveJitter, ARegularClockHasNoneAndDroppedFramesDoNotCount) {
  const field::DeviceFigure regular = receive_jitter_s(frames(600, 40.0, 0.0, 1, 7));
  ASSERT_TRUE(regular.measured);
  EXPECT_LT(regular.value, 1e-9);
  const field::DeviceFigure dropped = receive_jitter_s(frames(6000, 60.0, 0.003, 1, 10));
  ASSERT_TRUE(dropped.measured);
  EXPECT_NEAR(dropped.value, 0.003 / std::sqrt(12.0), 0.1e-3);
}

TEST(ReceiveJitter, TheSensorWithTheMostSamplesIsUsed) {
  std::vector<Sample> samples = frames(3000, 60.0, 0.003, 3);
  std::erase_if(samples, [n = 0](const Sample& s) mutable { return s.sensor_id == 2 && (n++ % 2 == 0); });
  const field::DeviceFigure f = receive_jitter_s(samples);
  ASSERT_TRUE(f.measured);
  EXPECT_EQ(f.samples, 2999u);  // sensor 1 or 3, not the half-dropped 2
}

TEST(ReceiveJitter, TooFewFramesAreNotMeasured) {
  EXPECT_FALSE(receive_jitter_s({}).measured);
  const field::DeviceFigure f = receive_jitter_s(frames(20, 60.0, 0.003));
  EXPECT_FALSE(f.measured);
  EXPECT_TRUE(std::isnan(f.value));
}

}  // namespace
}  // namespace hybridtrack::session
