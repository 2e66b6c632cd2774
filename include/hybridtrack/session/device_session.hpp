#pragma once
/// What a run on the user's own devices (a Flock of Birds, an NDI tracker, or a replayed
/// recording) takes from the user's files, and only from them: the tools from tool files,
/// the calibration from a calibration file made with these devices (`hybridtrack collect`,
/// then `hybridtrack calibrate-session`), and from that calibration the EM jitter law (the
/// detectors' thresholds), the latencies and the calibration's own error. A figure that
/// could not be measured keeps a documented default and is listed as "assumed".
///
/// Nothing here reads a simulated scene: a run without a tool file, without a calibration
/// file, or with a calibration made for other devices or tools is refused with one line that
/// names what is missing and the command that makes it.

#include <optional>
#include <string>
#include <vector>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/core/tool_definition.hpp"
#include "hybridtrack/field/calibration.hpp"
#include "hybridtrack/fusion/engine.hpp"
#include "hybridtrack/fusion/tool_estimator.hpp"
#include "hybridtrack/session/run_config.hpp"

namespace hybridtrack::session {

/// The kind a device configuration stands for in calibration files: "fob", "ndi", "replay"
/// or "sim".
[[nodiscard]] std::string device_kind(const DeviceConfig& device);

/// Reads every tool file, in order; the error names the file. Checks the set
/// (`validate_tool_set`): names and channels unique.
[[nodiscard]] Result<std::vector<ToolDefinition>> read_tool_files(const std::vector<std::string>& paths);

/// The tool poses are served relative to: none for `reference = "optical"`, else the index of
/// the tool named (it must be tracked and have an optical marker; the message names it).
[[nodiscard]] Result<std::optional<std::size_t>> reference_tool_index(const FusionConfig& fusion,
                                                                      const std::vector<ToolDefinition>& tools);

/// A run's tools, calibration and engine settings (see the file comment).
struct DeviceSession {
  std::vector<ToolDefinition> tools;
  field::Calibration calibration;
  fusion::EngineOptions options;
  /// The RMS position error to state for the optical tracker's samples (mm): the driver's
  /// figure unless the measured jitter says more; none: keep the driver's.
  std::optional<double> optical_error_mm;
  /// One line per figure for the start-up summary: "EM latency 12.4 ms (measured, sd 0.6 ms)".
  std::vector<std::string> figures;
};

/// Builds the session of `config`'s devices (at least one not "sim") for `mode`. Fails naming
/// what is missing and how to make it (see the file comment); a configured latency or
/// error_mm overrides the calibration's.
[[nodiscard]] Result<DeviceSession> prepare_device_session(const RunConfig& config, fusion::FusionMode mode);

/// Checks that the connected device is the one the calibration was made with: when the
/// calibration names a serial number (`DeviceFigures::serial`), the device must report the
/// same (`model`, `serial` as it reported them; empty: it reports none). `role` is "em" or
/// "optical". Fails naming both serial numbers, the calibration file and how to calibrate
/// this device. Nothing to compare (no figures, no serial in the calibration) passes.
[[nodiscard]] Result<void> check_device_identity(std::string_view role, std::string_view model,
                                                 std::string_view serial, const field::Calibration& calibration,
                                                 std::string_view calibration_file);

}  // namespace hybridtrack::session
