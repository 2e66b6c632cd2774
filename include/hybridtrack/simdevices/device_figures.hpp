#pragma once
/// What a user's calibration session measures about simulated devices, from their output
/// over the calibration run alone (the samples a host receives, never the scene's truth):
///  - the EM latency against the optical one, by temporal calibration of the tools' motion
///    (`session::em_latency_between_dwells`), with its uncertainty;
///  - the EM jitter law from the moving sensors (`field::motion_jitter_windows`, then
///    `field::fit_em_jitter_law`);
///  - the optical latency as the device's documentation states it, which a user configures:
///    an optical tracker's latency cannot be measured from its own data.
/// Once the calibration is fitted, `refine_em_latency` sharpens the EM latency by the
/// registered positions (`registration::registered_time_offset`).
/// The engine of a simulated run is configured from these, as a real run is from its
/// calibration file (`default_engine_options`).

#include <string>
#include <vector>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/core/sample.hpp"
#include "hybridtrack/core/tool_definition.hpp"
#include "hybridtrack/field/calibration.hpp"
#include "hybridtrack/sim/scene.hpp"

namespace hybridtrack::simdevices {

/// The measured figures of a scene's two devices and how they were found.
struct SimDeviceFigures {
  field::DeviceFigures em, optical;  ///< kind "sim:<scene name>"
  std::vector<std::string> notes;    ///< one line per figure: measured how, or why assumed
};

/// The optical latency the scene's optical tracker states (s): what a user would configure.
[[nodiscard]] double stated_optical_latency_s(const sim::Scene& scene);

/// What the host receives from a scene's devices over [0, until_s), simulated with the
/// scene's own seed, and the tools as the session knows them.
struct SimDeviceSamples {
  std::vector<Sample> optical, em;
  std::vector<ToolDefinition> tools;
};

/// The samples above. Fails when the scene cannot be simulated or has no tracked tool.
[[nodiscard]] Result<SimDeviceSamples> sim_device_samples(const sim::Scene& scene, double until_s);

/// Measures the figures above on `samples` of `scene`'s devices; a figure that cannot be
/// measured is kept as the device's stated one, marked not measured, with a note saying why.
[[nodiscard]] SimDeviceFigures measure_sim_device_figures(const sim::Scene& scene, const SimDeviceSamples& samples);

/// Refines figures.em.latency_s with `calibration` (registration and field model): each
/// corrected EM position of a tool's first sensor against the optical position of the same
/// point. Keeps the figure and adds a note when the refinement is not usable.
void refine_em_latency(const SimDeviceSamples& samples, const field::Calibration& calibration,
                       SimDeviceFigures& figures);

}  // namespace hybridtrack::simdevices
