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
///     read as positions (0,0,0) and (d,0,0) with `distance_only` set.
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

namespace hybridtrack::io {

/// The known geometry of a rigid body carrying several EM sensors.
struct BodyDescription {
  std::string name;                                  ///< body name ("Plate"); "body" when not given
  std::vector<std::string> sensors;                  ///< sensor names, in file order
  std::vector<Eigen::Vector3d> p_sensor_in_body_mm;  ///< each sensor's position in the body frame (mm)
  std::vector<Eigen::Quaterniond> q_body_sensor;     ///< each sensor's R_body_sensor (unit); empty when not given
  /// Only the distance between the two sensors is known: positions are (0,0,0), (d,0,0).
  bool distance_only = false;
};

/// Reads a body file; errors name the file.
[[nodiscard]] Result<BodyDescription> read_body_file(const std::filesystem::path& path);
/// Parses body JSON; `source_name` (e.g. the file name) is named in every error.
[[nodiscard]] Result<BodyDescription> parse_body_json(std::string_view text, std::string_view source_name);

}  // namespace hybridtrack::io
