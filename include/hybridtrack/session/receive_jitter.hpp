#pragma once
/// How much a device's host receive times wander about its own regular frame clock: a
/// tracker measures at a fixed rate, so the intervals between the host times of one
/// sensor's successive samples scatter only by the transport's and the host's jitter.
/// With independent per-sample jitter of sd s, an interval scatters by sqrt(2) s about the
/// frame period; s is taken as 1.4826 MAD / sqrt(2) of the intervals (robust to the odd
/// late sample), over intervals within half a period of the median one (a dropped frame
/// makes a double interval, which is skipped).

#include <span>

#include "hybridtrack/core/sample.hpp"
#include "hybridtrack/field/calibration.hpp"

namespace hybridtrack::session {

/// The per-sample sd of the receive time (s) from the sensor with the most samples in
/// `samples` (all of one device, in arrival order; any status: a frame arrives whether or
/// not it saw the sensor). Measured with at least 20 intervals; else not measured (NaN).
[[nodiscard]] field::DeviceFigure receive_jitter_s(std::span<const Sample> samples);

}  // namespace hybridtrack::session
