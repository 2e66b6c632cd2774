#pragma once
// Output helpers shared by the subcommands: Eigen values as JSON arrays, atomic JSON files,
// a transform printed as a matrix.

#include <filesystem>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/core/pose.hpp"

namespace hybridtrack::app {

/// A 4x4 transform as 16 numbers, row-major.
nlohmann::json to_json_row_major(const Pose& T);
/// A finite number as itself, NaN or +-inf as null (JSON has no such numbers).
nlohmann::json finite_or_null(double v);
/// A 3-vector as 3 numbers.
nlohmann::json to_json(const Eigen::Vector3d& v);
/// Prints a 4x4 transform to stdout, one row per line (rotation 6 decimals, mm 4).
void print_matrix(const Pose& T);
/// Writes `j` (pretty, 2-space indent) to `path` atomically.
Result<void> write_json_file(const std::filesystem::path& path, const nlohmann::json& j);

}  // namespace hybridtrack::app
