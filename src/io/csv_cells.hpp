#pragma once
// Cells of a CSV row read as geometry, shared by the io readers: a 3-vector of numbers and a
// unit quaternion (scalar first) checked against kTextRotationTolerance. Private to src/io.

#include <fmt/format.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <cmath>
#include <cstddef>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/core/pose.hpp"
#include "hybridtrack/io/csv_table.hpp"

namespace hybridtrack::io::detail {

/// Columns `cols` of `row` as a vector (mm); the error names the line and column.
inline Result<Eigen::Vector3d> vector_at(const CsvTable& t, std::size_t row, const std::array<std::size_t, 3>& cols) {
  Eigen::Vector3d v;
  for (int k = 0; k < 3; ++k) {
    auto x = t.number(row, cols[static_cast<std::size_t>(k)]);
    if (!x) return std::unexpected(x.error());
    v(k) = *x;
  }
  return v;
}

/// Columns `cols` of `row` as a unit quaternion (w, x, y, z), normalised; fails naming the
/// line, the columns and the norm when it is not 1 within kTextRotationTolerance.
inline Result<Eigen::Quaterniond> quaternion_at(const CsvTable& t, std::size_t row,
                                                const std::array<std::size_t, 4>& cols) {
  std::array<double, 4> v{};
  for (std::size_t k = 0; k < 4; ++k) {
    auto x = t.number(row, cols[k]);
    if (!x) return std::unexpected(x.error());
    v[k] = *x;
  }
  const Eigen::Quaterniond q(v[0], v[1], v[2], v[3]);
  if (std::abs(q.norm() - 1.0) > kTextRotationTolerance) {
    return fail(ErrorCode::Parse,
                fmt::format("{}: line {}, columns '{}'..'{}': quaternion ({}, {}, {}, {}) has norm {:.6g}, not 1 "
                            "(+- {})",
                            t.source_name(), t.line_of(row), t.columns()[cols[0]], t.columns()[cols[3]], v[0], v[1],
                            v[2], v[3], q.norm(), kTextRotationTolerance));
  }
  return q.normalized();
}

}  // namespace hybridtrack::io::detail
