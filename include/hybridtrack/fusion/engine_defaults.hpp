#pragma once
/// hybridtrack's default engine settings, from what the user's devices and files give:
/// the calibration (its cross-validated error becomes the allowance of EM corrected without
/// an online bias where it has no local error map) and the EM tracker's jitter law (the detectors' thresholds), for either
/// fusion mode. The simulated devices use the same policy with the scene's figures.
///
///  - fused: the shape, pair-distance and temporal detectors with noise-model thresholds at a
///    1 % false-alarm rate per tool and cycle (the optical cross-check's role is played by the
///    online bias);
///  - arbitration (the paper, Fig. 1): its two-sensor check (eq. 4) at a fixed 1 mm threshold.
/// Device ids: the optical tracker 0, the EM tracker 1; latencies 0 (set them after). The
/// clock's share of the bound (`time_bound_s`) from the calibration's latency figures.

#include <optional>

#include "hybridtrack/detection/noise_model.hpp"
#include "hybridtrack/field/calibration.hpp"
#include "hybridtrack/fusion/engine.hpp"
#include "hybridtrack/fusion/tool_estimator.hpp"

namespace hybridtrack::fusion {

/// The defaults above for `mode`, with `noise` as the EM jitter and `calibration`'s figures;
/// `optical_latency_sd_s` as in `time_bound_s` (the configured figure, when there is one).
[[nodiscard]] EngineOptions default_engine_options(FusionMode mode, const detection::NoiseModel& noise,
                                                   const field::Calibration& calibration,
                                                   std::optional<double> optical_latency_sd_s = std::nullopt);

/// A latency taken on trust is uncertain by this (s, 1 sd) when nothing states how much.
inline constexpr double kAssumedLatencySdS = 0.005;
/// A 1-sd time error times this is its two-sided 99.9 % bound (normal quantile 0.9995).
inline constexpr double kTimeBoundSigmas = 3.29;

/// The clock's share of the bound, FusionOptions::time_bound_s (s):
///   kTimeBoundSigmas sqrt(sd_opt^2 + sd_em^2 + jitter_opt^2 + jitter_em^2),
/// sd_opt: the optical latency's sd (`optical_latency_sd_s` when set, else the calibration's,
/// else kAssumedLatencySdS); sd_em: the EM latency's sd as measured against the optical one
/// (kAssumedLatencySdS when not measured); jitter: each device's measured receive jitter
/// (0 when not measured).
[[nodiscard]] double time_bound_s(const field::Calibration& calibration,
                                  std::optional<double> optical_latency_sd_s = std::nullopt);

/// The detectors' noise model of a calibration's jitter law (the same law, field by field).
[[nodiscard]] detection::NoiseModel noise_model_of(const field::EmJitterLaw& law);

}  // namespace hybridtrack::fusion
