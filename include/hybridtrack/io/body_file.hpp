#pragma once
/// A body file (`detect --body`): JSON describing the known geometry of a rigid body that
/// carries several EM sensors. Two forms:
///   full layout:
///     { "name": "Plate", "sensors": [ {"name": "s1", "position_mm": [-20, 0, -5]},
///                                     {"name": "s2", "position_mm": [83, 0, -5], "orientation": [1, 0, 0, 0]} ] }
///     position_mm: the sensor's position in the body frame (3 finite numbers, mm);
///     orientation: R_body_sensor as qw,qx,qy,qz (scalar first), for every sensor or none,
///     finite and of unit norm within kTextRotationTolerance (normalised on reading).
///   distance only (two sensors whose separation is all that is known):
///     { "name": "Plate", "sensors": ["s1", "s2"], "pair_distance_mm": 103.0 }
///     read as positions (0,0,0) and (d,0,0).
/// Read as a `ToolDefinition` without an optical part: sensor k has channel k + 1, its
/// T_tool_sensor from position and orientation (`orientation_known` false without one). A
/// tool file (`io/tool_file.hpp`) describes the same body and more.
/// `name` is optional (default "body"); sensor names are non-empty and unique; a body has
/// at least 2 sensors. Unknown keys (top level or in a sensor) are errors naming the key.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/core/pose.hpp"
#include "hybridtrack/core/tool_definition.hpp"

namespace hybridtrack::io {

/// Reads a body file; errors name the file.
[[nodiscard]] Result<ToolDefinition> read_body_file(const std::filesystem::path& path);
/// Parses body JSON; `source_name` (e.g. the file name) is named in every error.
[[nodiscard]] Result<ToolDefinition> parse_body_json(std::string_view text, std::string_view source_name);

}  // namespace hybridtrack::io
