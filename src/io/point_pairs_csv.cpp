#include "hybridtrack/io/point_pairs_csv.hpp"

#include <array>

#include <fmt/format.h>

#include "hybridtrack/io/text_file.hpp"

namespace hybridtrack::io {

Result<PointPairs> point_pairs_from_table(const CsvTable& table) {
  constexpr std::array<const char*, 6> kNames{"moving_x", "moving_y", "moving_z", "fixed_x", "fixed_y", "fixed_z"};
  std::array<std::size_t, 6> cols{};
  for (std::size_t k = 0; k < kNames.size(); ++k) {
    auto c = table.require_column(kNames[k]);
    if (!c) return std::unexpected(c.error());
    cols[k] = *c;
  }
  const std::optional<std::size_t> weight_col = table.column("weight");
  PointPairs pairs;
  pairs.moving.reserve(table.row_count());
  pairs.fixed.reserve(table.row_count());
  for (std::size_t r = 0; r < table.row_count(); ++r) {
    std::array<double, 6> v{};
    for (std::size_t k = 0; k < 6; ++k) {
      auto x = table.number(r, cols[k]);
      if (!x) return std::unexpected(x.error());
      v[k] = *x;
    }
    pairs.moving.emplace_back(v[0], v[1], v[2]);
    pairs.fixed.emplace_back(v[3], v[4], v[5]);
    if (weight_col) {
      auto w = table.number(r, *weight_col);
      if (!w) return std::unexpected(w.error());
      if (*w < 0.0) {
        return fail(ErrorCode::Parse, fmt::format("{}: line {}, column 'weight': {} is negative", table.source_name(),
                                                  table.line_of(r), *w));
      }
      pairs.weights.push_back(*w);
    }
  }
  return pairs;
}

Result<PointPairs> read_point_pairs_csv(const std::filesystem::path& path) {
  auto table = CsvTable::read(path);
  if (!table) return std::unexpected(table.error());
  return point_pairs_from_table(*table);
}

Result<void> write_point_pairs_csv(const std::filesystem::path& path, const PointPairs& pairs) {
  if (pairs.moving.size() != pairs.fixed.size() || (!pairs.weights.empty() && pairs.weights.size() != pairs.moving.size())) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("{}: {} moving, {} fixed and {} weights do not pair up", path.string(),
                            pairs.moving.size(), pairs.fixed.size(), pairs.weights.size()));
  }
  std::string out = "moving_x,moving_y,moving_z,fixed_x,fixed_y,fixed_z";
  out += pairs.weights.empty() ? "\n" : ",weight\n";
  for (std::size_t i = 0; i < pairs.moving.size(); ++i) {
    const Eigen::Vector3d& m = pairs.moving[i];
    const Eigen::Vector3d& f = pairs.fixed[i];
    out += fmt::format("{},{},{},{},{},{}", m.x(), m.y(), m.z(), f.x(), f.y(), f.z());
    out += pairs.weights.empty() ? "\n" : fmt::format(",{}\n", pairs.weights[i]);
  }
  return write_text_file_atomic(path, out);
}

}  // namespace hybridtrack::io
