#pragma once
/// hybridtrack's default engine settings, from what the user's devices and files give:
/// the calibration (its cross-validated error becomes the allowance of EM corrected without
/// an online bias) and the EM tracker's jitter law (the detectors' thresholds), for either
/// fusion mode. The simulated devices use the same policy with the scene's figures.
///
///  - fused: the shape, pair-distance and temporal detectors with noise-model thresholds at a
///    1 % false-alarm rate per tool and cycle (the optical cross-check's role is played by the
///    online bias);
///  - arbitration (the paper, Fig. 1): its two-sensor check (eq. 4) at a fixed 1 mm threshold.
/// Device ids: the optical tracker 0, the EM tracker 1; latencies 0 (set them after).

#include "hybridtrack/detection/noise_model.hpp"
#include "hybridtrack/field/calibration.hpp"
#include "hybridtrack/fusion/engine.hpp"
#include "hybridtrack/fusion/tool_estimator.hpp"

namespace hybridtrack::fusion {

/// The defaults above for `mode`, with `noise` as the EM jitter and `calibration`'s figures.
[[nodiscard]] EngineOptions default_engine_options(FusionMode mode, const detection::NoiseModel& noise,
                                                   const field::Calibration& calibration);

/// The detectors' noise model of a calibration's jitter law (the same law, field by field).
[[nodiscard]] detection::NoiseModel noise_model_of(const field::EmJitterLaw& law);

}  // namespace hybridtrack::fusion
