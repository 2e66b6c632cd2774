#include "hybridtrack/fusion/engine_defaults.hpp"

#include <cmath>

#include "hybridtrack/core/numbers.hpp"

namespace hybridtrack::fusion {

EngineOptions default_engine_options(FusionMode mode, const detection::NoiseModel& noise,
                                     const field::Calibration& calibration, std::optional<double> optical_latency_sd_s) {
  EngineOptions o;
  o.optical_device = 0;
  o.em_device = 1;
  o.fusion.mode = mode;
  o.detectors.noise = noise;
  if (std::isfinite(calibration.fit.cv_p95_mm)) o.fusion.calibration_allowance_mm = calibration.fit.cv_p95_mm;
  if (calibration.bound_coverage.measured) o.fusion.em_systematic_extra_mm = calibration.bound_coverage.extra_mm;
  o.fusion.time_bound_s = time_bound_s(calibration, optical_latency_sd_s);
  if (mode == FusionMode::Arbitration) {
    o.detectors.detectors = 1u << detection::detector_index("pair-distance");
    o.detectors.fixed_threshold_mm = 1.0;
  } else {
    o.detectors.detectors = (1u << detection::detector_index("pair-distance")) |
                            (1u << detection::detector_index("shape")) | (1u << detection::detector_index("temporal"));
    const double share = 0.01 / 3.0;
    o.detectors.false_alarm_rate = {share, share, share, share, share};
  }
  return o;
}

double time_bound_s(const field::Calibration& calibration, std::optional<double> optical_latency_sd_s) {
  const auto finite_or = [](double v, double fallback) { return std::isfinite(v) ? v : fallback; };
  const auto jitter_of = [&](const std::optional<field::DeviceFigures>& d) {
    return d && d->receive_jitter_s.measured ? finite_or(d->receive_jitter_s.value, 0.0) : 0.0;
  };
  const std::optional<field::DeviceFigures>& optical = calibration.optical_figures;
  const std::optional<field::DeviceFigures>& em = calibration.em_figures;
  const double sd_optical = optical_latency_sd_s
                                ? *optical_latency_sd_s
                                : finite_or(optical ? optical->latency_s.sd : kNaN, kAssumedLatencySdS);
  const double sd_em =
      em && em->latency_s.measured ? finite_or(em->latency_s.sd, kAssumedLatencySdS) : kAssumedLatencySdS;
  const double jitter_optical = jitter_of(optical);
  const double jitter_em = jitter_of(em);
  return kTimeBoundSigmas * std::sqrt(sd_optical * sd_optical + sd_em * sd_em + jitter_optical * jitter_optical +
                                      jitter_em * jitter_em);
}

detection::NoiseModel noise_model_of(const field::EmJitterLaw& law) {
  detection::NoiseModel n;
  n.sigma_ref_mm = law.sigma_ref_mm;
  n.range_ref_mm = law.range_ref_mm;
  n.exponent = law.exponent;
  n.sigma_floor_mm = law.floor_mm;
  n.orientation_sigma_ref_deg = law.orientation_sigma_ref_deg;
  n.orientation_exponent = law.orientation_exponent;
  return n;
}

}  // namespace hybridtrack::fusion
