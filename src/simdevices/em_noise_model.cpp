#include "hybridtrack/simdevices/em_noise_model.hpp"

#include <algorithm>
#include <cmath>

#include "hybridtrack/core/pose.hpp"
#include "hybridtrack/sim/em_field.hpp"
#include "hybridtrack/sim/em_solver.hpp"

namespace hybridtrack::simdevices {

detection::NoiseModel noise_model_of(const sim::EmDeviceSpec& em) {
  // The solved position's noise is almost all tangential (two axes of about RMS / sqrt(2)
  // each, the radial one about 0.13 RMS): the isotropic model takes the larger per-axis
  // sigma, so its chi-square tests are conservative.
  detection::NoiseModel noise;
  noise.sigma_ref_mm = std::max(em.position_noise_mm, 1e-6) / std::sqrt(2.0);
  noise.range_ref_mm = em.noise_range_mm;
  const double sigma_fu =
      sim::field_noise_sigma(sim::kDefaultCoilMoment, std::max(em.position_noise_mm, 1e-6), em.noise_range_mm);
  const sim::EmJitter jitter = sim::predicted_jitter(sim::kDefaultCoilMoment, sigma_fu, em.noise_range_mm);
  noise.orientation_sigma_ref_deg = rad_to_deg(jitter.angle_rms_rad) / std::sqrt(2.0);
  return noise;
}

}  // namespace hybridtrack::simdevices
