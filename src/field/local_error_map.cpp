#include "hybridtrack/field/local_error_map.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>

#include "hybridtrack/core/statistics.hpp"

namespace hybridtrack::field {
namespace {

constexpr int kMaxCellsPerAxis = 200;  ///< a map larger than this is a unit mistake (10 m at 50 mm)

}  // namespace

double LocalErrorMap::at(const Eigen::Vector3d& p_em_mm) const {
  if (empty()) return std::numeric_limits<double>::quiet_NaN();
  std::array<int, 3> c{};
  for (int k = 0; k < 3; ++k) {
    const double u = std::floor((p_em_mm[k] - origin_em_mm[k]) / cell_mm);
    c[k] = std::isfinite(u) ? static_cast<int>(std::clamp(u, 0.0, static_cast<double>(cells[k] - 1))) : 0;
  }
  return error_mm[static_cast<std::size_t>(c[0] + cells[0] * (c[1] + cells[1] * c[2]))];
}

double LocalErrorMap::min_mm() const {
  if (empty()) return std::numeric_limits<double>::quiet_NaN();
  return *std::min_element(error_mm.begin(), error_mm.end());
}

double LocalErrorMap::max_mm() const {
  if (empty()) return std::numeric_limits<double>::quiet_NaN();
  return *std::max_element(error_mm.begin(), error_mm.end());
}

Result<void> validate(const LocalErrorMap& map) {
  if (map.empty()) return {};
  if (!(std::isfinite(map.cell_mm) && map.cell_mm > 0.0)) {
    return fail(ErrorCode::InvalidArgument, fmt::format("local error map: cell_mm {} is not > 0", map.cell_mm));
  }
  if (!map.origin_em_mm.allFinite()) {
    return fail(ErrorCode::InvalidArgument, "local error map: origin_em_mm is not finite");
  }
  std::size_t count = 1;
  for (const int n : map.cells) {
    if (n < 1 || n > kMaxCellsPerAxis) {
      return fail(ErrorCode::InvalidArgument,
                  fmt::format("local error map: {} cells along an axis (need 1 to {})", n, kMaxCellsPerAxis));
    }
    count *= static_cast<std::size_t>(n);
  }
  if (map.error_mm.size() != count) {
    return fail(ErrorCode::InvalidArgument, fmt::format("local error map: {} values for {} x {} x {} cells",
                                                        map.error_mm.size(), map.cells[0], map.cells[1], map.cells[2]));
  }
  for (std::size_t i = 0; i < count; ++i) {
    if (!(std::isfinite(map.error_mm[i]) && map.error_mm[i] >= 0.0)) {
      return fail(ErrorCode::InvalidArgument,
                  fmt::format("local error map: value {} of cell {} is not a finite value >= 0", map.error_mm[i], i));
    }
  }
  if (!(map.quantile > 0.0 && map.quantile <= 1.0)) {
    return fail(ErrorCode::InvalidArgument, fmt::format("local error map: quantile {} is not in (0, 1]", map.quantile));
  }
  if (!(std::isfinite(map.global_mm) && map.global_mm >= 0.0)) {
    return fail(ErrorCode::InvalidArgument, fmt::format("local error map: global_mm {} is not >= 0", map.global_mm));
  }
  return {};
}

Result<LocalErrorMap> build_local_error_map(const std::vector<Eigen::Vector3d>& p_em_mm,
                                            const std::vector<double>& held_out_mm,
                                            const LocalErrorMapOptions& options) {
  if (p_em_mm.empty() || p_em_mm.size() != held_out_mm.size()) {
    return fail(ErrorCode::InvalidArgument, fmt::format("local error map: {} positions and {} held-out errors",
                                                        p_em_mm.size(), held_out_mm.size()));
  }
  if (!(std::isfinite(options.cell_mm) && options.cell_mm > 0.0 && std::isfinite(options.radius_mm) &&
        options.radius_mm > 0.0)) {
    return fail(ErrorCode::InvalidArgument, fmt::format("local error map: cell {} mm and radius {} mm must be > 0",
                                                        options.cell_mm, options.radius_mm));
  }
  if (!(options.quantile > 0.0 && options.quantile <= 1.0) || options.min_samples < 1) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("local error map: quantile {} must be in (0, 1] and min_samples {} >= 1", options.quantile,
                            options.min_samples));
  }
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
  Eigen::Vector3d hi = -lo;
  for (std::size_t i = 0; i < p_em_mm.size(); ++i) {
    if (!p_em_mm[i].allFinite() || !(std::isfinite(held_out_mm[i]) && held_out_mm[i] >= 0.0)) {
      return fail(ErrorCode::InvalidArgument,
                  fmt::format("local error map: sample {} has a non-finite position or an error {} that is not >= 0",
                              i, held_out_mm[i]));
    }
    lo = lo.cwiseMin(p_em_mm[i]);
    hi = hi.cwiseMax(p_em_mm[i]);
  }

  LocalErrorMap map;
  map.origin_em_mm = lo;
  map.cell_mm = options.cell_mm;
  map.quantile = options.quantile;
  const double q_percent = 100.0 * options.quantile;
  map.global_mm = percentile(held_out_mm, q_percent);
  for (int k = 0; k < 3; ++k) {
    const double n = std::floor((hi[k] - lo[k]) / options.cell_mm) + 1.0;
    if (n > kMaxCellsPerAxis) {
      return fail(ErrorCode::InvalidArgument,
                  fmt::format("local error map: the samples span {} mm along axis {}, more than {} cells of {} mm",
                              hi[k] - lo[k], k, kMaxCellsPerAxis, options.cell_mm));
    }
    map.cells[static_cast<std::size_t>(k)] = static_cast<int>(n);
  }
  map.error_mm.reserve(static_cast<std::size_t>(map.cells[0]) * map.cells[1] * map.cells[2]);
  std::vector<double> near, far;
  for (int z = 0; z < map.cells[2]; ++z) {
    for (int y = 0; y < map.cells[1]; ++y) {
      for (int x = 0; x < map.cells[0]; ++x) {
        const Eigen::Vector3d centre = lo + options.cell_mm * Eigen::Vector3d(x + 0.5, y + 0.5, z + 0.5);
        near.clear();
        far.clear();
        for (std::size_t i = 0; i < p_em_mm.size(); ++i) {
          const double d = (p_em_mm[i] - centre).norm();
          if (d <= options.radius_mm) near.push_back(held_out_mm[i]);
          if (d <= 2.0 * options.radius_mm) far.push_back(held_out_mm[i]);
        }
        double value = 0.0;
        if (near.size() >= options.min_samples) {
          value = percentile(near, q_percent);
        } else if (far.size() >= options.min_samples) {
          value = percentile(far, q_percent);
        } else {
          value = std::max(map.global_mm, far.empty() ? 0.0 : *std::max_element(far.begin(), far.end()));
        }
        map.error_mm.push_back(value);
      }
    }
  }
  return map;
}

}  // namespace hybridtrack::field
