#pragma once
/// The detectors' noise model of a simulated EM device.

#include "hybridtrack/detection/noise_model.hpp"
#include "hybridtrack/sim/scene.hpp"

namespace hybridtrack::simdevices {

/// The noise model of a simulated EM device (the simulator's r^4 and r^3 laws): per-axis
/// sigma RMS / sqrt(2) from its RMS 3-D jitter at its reference range, because the solved
/// position's noise lies almost all in the two tangential axes (measured: 1.65 mm
/// tangential, 0.31 mm radial per axis at 458 mm for 2.4 mm RMS); orientation likewise.
[[nodiscard]] detection::NoiseModel noise_model_of(const sim::EmDeviceSpec& em);

}  // namespace hybridtrack::simdevices
