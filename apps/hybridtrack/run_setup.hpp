#pragma once
// What `run` and `replay` set up before the devices start: the configuration (file, then the
// command line over it), the calibration, the tracked tools and the engine settings. With
// simulated devices they come from the scenario (its start-up calibration, its world); with
// the user's devices (fob, ndi, replay) from the user's tool and calibration files only
// (`session::prepare_device_session`), and the scene, if any, serves only to judge emulated
// devices against their truth. Errors are printed; the caller returns the code.

#include <cstdint>
#include <expected>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "hybridtrack/core/tool_definition.hpp"
#include "hybridtrack/fusion/engine.hpp"
#include "hybridtrack/fusion/tool_estimator.hpp"
#include "hybridtrack/io/recording.hpp"
#include "hybridtrack/session/run_config.hpp"
#include "hybridtrack/sim/world.hpp"
#include "hybridtrack/simdevices/sim_session.hpp"
#include "startup_calibration.hpp"

namespace hybridtrack::app {

struct RunSetup {
  session::RunConfig config;
  fusion::FusionMode mode = fusion::FusionMode::Fused;
  /// Every device is simulated: the scene, the world and the start-up calibration are set.
  bool simulated = true;
  /// The user's tools (tool files; devices not simulated), in engine tool order.
  std::vector<ToolDefinition> tool_definitions;
  /// Start-up lines of the device figures (measured or assumed); devices not simulated.
  std::vector<std::string> figures;
  std::optional<double> optical_error_mm;  ///< from the calibration's optical jitter (see DeviceSession)
  sim::Scene scene;         ///< the scenario as loaded (its seed made the calibration); simulated only
  std::uint64_t seed = 0;   ///< noise seed of the run
  double duration_s = 0.0;  ///< what the run streams (s)
  StartupCalibration calibration;
  std::unique_ptr<sim::SimulatedWorld> world;  ///< the run's world (the run seed); simulated only
  /// The engine's tools; `scene_tool` is set for simulated devices only.
  simdevices::SimSession session;
  fusion::EngineOptions options;
  /// The frame the poses are served in: "Tracker" (the optical tracker's) or the reference tool's name.
  std::string reference_name = "Tracker";
};

/// Reads `config_path` (empty: the defaults); the error is printed naming the file.
[[nodiscard]] std::expected<session::RunConfig, int> load_run_config(const std::string& config_path);

/// Builds everything from `config`, printing what it does ("calibration: ...") to stdout and
/// what fails to stderr. `quiet` leaves out the progress lines. Simulated devices cannot be
/// mixed with the user's (emulate a device instead: `hybridtrack emulate`).
[[nodiscard]] std::expected<RunSetup, int> prepare_run(session::RunConfig config, bool quiet = false);

/// The transform names `tools` are served under, relative to `reference_name` ("Tracker" or
/// a tool): "<Tool>To<reference>" ("<Reference>ToTracker" for the reference tool itself,
/// which the engine serves in the tracker's frame), cut to 20 characters.
[[nodiscard]] std::vector<std::string> served_device_names(const std::vector<ToolDefinition>& tools,
                                                           const std::string& reference_name);

/// The recording header of a session set up so (`utc_start_s` left to the caller).
[[nodiscard]] io::RecordingInfo recording_info(const RunSetup& setup);

}  // namespace hybridtrack::app
