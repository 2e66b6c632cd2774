#pragma once
/// A tracked tool as the user's devices see it: its name, its optical part (which tool the
/// optical tracker reports, the marker geometry or NDI ROM file that defines it), its EM
/// sensors (which sensor of the EM tracker, and where it sits in the tool frame), an optional
/// tip and per-tool limits. The one tool type of hybridtrack: the fusion engine, the
/// detectors, recordings and the simulator all describe tools with it, and tool files
/// (`io/tool_file.hpp`, docs/file-formats.md) store it.
///
/// Frames: the tool frame is the optical marker's frame (the frame the optical tracker's pose
/// T_opt_tool is given in); `T_tool_sensor` maps EM sensor coordinates into it.

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/core/pose.hpp"

namespace hybridtrack {

/// Where a tool's marker comes from in the optical tracker's output.
struct ToolOpticalPart {
  /// The sensor_id of the tool's poses in the optical device's samples. For a real device the
  /// tool's position in the device's report order, from 1 (NDI: the k-th tool definition
  /// loaded); for a simulated device (and its recordings) the simulator's handle, from 0.
  std::uint32_t channel = 1;
  std::string rom_file;                      ///< NDI tool definition (ROM) file; empty: none
  std::vector<Eigen::Vector3d> markers_mm;  ///< marker positions in the tool frame (mm); empty: not given
};

/// One EM sensor fixed to a tool.
struct ToolSensor {
  std::string name;  ///< unique within the tool ("tip")
  /// The sensor_id of its readings in the EM device's samples: for a real device its position
  /// in the device's report order, from 1 (Flock of Birds: the FBB address; NDI Aurora: the
  /// k-th port handle); for a simulated device (and its recordings) the simulator's sensor
  /// index, from 0.
  std::uint32_t channel = 1;
  Pose T_tool_sensor;  ///< sensor frame into the tool frame (mm)
  /// false: only the sensor's position on the tool is known (a body file or tool file that
  /// gives no orientation); the rotation of T_tool_sensor is then identity and never used.
  bool orientation_known = true;
  /// T_tool_sensor was measured (`hybridtrack handeye`) or given by the simulator; false: a
  /// design value the user typed, not yet measured.
  bool measured = false;
  /// 5: a 5-DOF sensor (no roll about its axis, z); 6: a full pose.
  int dof = 6;
  std::string provenance;  ///< how T_tool_sensor was found ("handeye 2026-12-24: 0.21 mm RMS")
};

/// Per-tool limits over the run's defaults.
struct ToolLimits {
  std::optional<double> error_limit_mm;  ///< a pose with a larger bound is never Ok (mm, > 0)
};

/// One tracked tool (see the file comment).
struct ToolDefinition {
  std::string name;  ///< PLUS style ("Stylus"): served as "<name>ToTracker"
  std::optional<ToolOpticalPart> optical;  ///< none: the tool has no optical marker
  std::vector<ToolSensor> sensors;         ///< its EM sensors; empty: no EM
  std::optional<Eigen::Vector3d> p_tip_in_tool_mm;  ///< the tip (`hybridtrack pivot`), mm
  std::string tip_provenance;                       ///< how the tip was found
  ToolLimits limits;

  [[nodiscard]] bool has_optical() const { return optical.has_value(); }
  [[nodiscard]] bool has_em() const { return !sensors.empty(); }
};

/// The optical channel of `tool`; none without an optical part.
[[nodiscard]] std::optional<std::uint32_t> optical_channel(const ToolDefinition& tool);
/// The EM channels of `tool`'s sensors, in sensor order.
[[nodiscard]] std::vector<std::uint32_t> em_channels(const ToolDefinition& tool);

/// Checks a tool: a non-empty name, an optical part or a sensor, unique non-empty sensor
/// names and channels, dof 5 or 6, finite marker and tip positions, a positive error limit.
/// The message names the tool and the field ("tool 'Stylus': sensors[1].channel 2 is used
/// twice").
[[nodiscard]] Result<void> validate(const ToolDefinition& tool);

/// Checks a tool set: each tool valid, names unique, no optical channel or EM channel used by
/// two tools.
[[nodiscard]] Result<void> validate_tool_set(const std::vector<ToolDefinition>& tools);

}  // namespace hybridtrack
