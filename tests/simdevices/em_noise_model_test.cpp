// noise_model_of: the detectors' noise model of a simulated EM device, from its jitter.
#include "hybridtrack/simdevices/em_noise_model.hpp"

#include <gtest/gtest.h>

#include <cmath>

#include "hybridtrack/core/pose.hpp"
#include "hybridtrack/sim/em_field.hpp"
#include "hybridtrack/sim/em_solver.hpp"

namespace hybridtrack::simdevices {
namespace {

TEST(NoiseModelOf, PerAxisSigmaIsTheRmsOverRootTwoAtTheNoiseRange) {
  sim::EmDeviceSpec em;
  em.position_noise_mm = 1.2;
  em.noise_range_mm = 400.0;
  const detection::NoiseModel noise = noise_model_of(em);
  EXPECT_DOUBLE_EQ(noise.sigma_ref_mm, 1.2 / std::sqrt(2.0));
  EXPECT_DOUBLE_EQ(noise.range_ref_mm, 400.0);
  EXPECT_NEAR(noise.sigma_mm(400.0), 1.2 / std::sqrt(2.0), 1e-12);
  EXPECT_NEAR(noise.sigma_mm(800.0), 16.0 * 1.2 / std::sqrt(2.0), 1e-9);  // r^4
  EXPECT_TRUE(validate(noise));
}

TEST(NoiseModelOf, OrientationSigmaFollowsTheDeviceJitter) {
  sim::EmDeviceSpec em;  // 0.5 mm at 305 mm: the device's angle jitter is about 0.19 deg RMS
  const detection::NoiseModel noise = noise_model_of(em);
  const double sigma_fu = sim::field_noise_sigma(sim::kDefaultCoilMoment, 0.5, 305.0);
  const double angle_rms_deg =
      rad_to_deg(sim::predicted_jitter(sim::kDefaultCoilMoment, sigma_fu, 305.0).angle_rms_rad);
  EXPECT_NEAR(noise.orientation_sigma_ref_deg, angle_rms_deg / std::sqrt(2.0), 1e-12);
  EXPECT_NEAR(noise.orientation_sigma_ref_deg, 0.19 / std::sqrt(2.0), 0.02);
  // Twice the position noise, twice the field noise, twice the angle jitter.
  em.position_noise_mm = 1.0;
  EXPECT_NEAR(noise_model_of(em).orientation_sigma_ref_deg, 2.0 * noise.orientation_sigma_ref_deg, 1e-9);
}

}  // namespace
}  // namespace hybridtrack::simdevices
