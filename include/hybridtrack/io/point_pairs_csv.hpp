#pragma once
/// Paired points for registration, read from CSV with a header row: columns
/// `moving_x,moving_y,moving_z,fixed_x,fixed_y,fixed_z` (mm) and an optional `weight`;
/// other columns are ignored.

#include <filesystem>
#include <vector>

#include <Eigen/Core>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/io/csv_table.hpp"

namespace hybridtrack::io {

/// Points paired by index: `moving[i]` (moving frame) and `fixed[i]` (fixed frame), mm.
struct PointPairs {
  std::vector<Eigen::Vector3d> moving;
  std::vector<Eigen::Vector3d> fixed;
  std::vector<double> weights;  ///< empty when the file has no `weight` column
};

/// Extracts the pairs from a parsed table; errors name the line and column.
[[nodiscard]] Result<PointPairs> point_pairs_from_table(const CsvTable& table);

/// Reads a pairs CSV file.
[[nodiscard]] Result<PointPairs> read_point_pairs_csv(const std::filesystem::path& path);

/// Writes pairs in the same format (with `weight` when weights are given), atomically
/// enough for tests and tools: the file is replaced only when writing succeeded.
[[nodiscard]] Result<void> write_point_pairs_csv(const std::filesystem::path& path, const PointPairs& pairs);

}  // namespace hybridtrack::io
