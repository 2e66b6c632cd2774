#include "hybridtrack/session/dwell_records_csv.hpp"

#include <fmt/format.h>

#include <array>
#include <cmath>

#include "hybridtrack/io/csv_table.hpp"

namespace hybridtrack::session {
namespace {

constexpr std::array<const char*, 25> kDwellColumns = {
    "dwell", "tool",  "sensor", "t_start", "t_end", "em_samples", "optical_samples", "em_x",     "em_y",
    "em_z",  "em_qw", "em_qx",  "em_qy",   "em_qz", "opt_x",      "opt_y",           "opt_z",    "opt_qw",
    "opt_qx", "opt_qy", "opt_qz", "em_sd_mm", "em_rotation_sd_deg", "optical_sd_mm", "range_mm"};

std::string pose_cells(const Pose& T) {
  const Eigen::Vector3d& p = T.translation();
  const Eigen::Quaterniond& q = T.rotation();
  return fmt::format("{:.6f},{:.6f},{:.6f},{:.12f},{:.12f},{:.12f},{:.12f}", p.x(), p.y(), p.z(), q.w(), q.x(), q.y(),
                     q.z());
}

}  // namespace

std::string format_dwell_records(std::span<const DwellRecord> records) {
  std::string out;
  for (std::size_t i = 0; i < kDwellColumns.size(); ++i) out += fmt::format("{}{}", i ? "," : "", kDwellColumns[i]);
  out += "\n";
  for (const DwellRecord& r : records) {
    out += fmt::format("{},{},{},{:.6f},{:.6f},{},{},{},{},{:.6f},{:.6f},{:.6f},{:.3f}\n", r.dwell, r.tool, r.sensor,
                       r.t_start_s, r.t_end_s, r.em_samples, r.optical_samples, pose_cells(r.T_em_sensor),
                       pose_cells(r.T_opt_tool), r.em_sd_mm, r.em_rotation_sd_deg, r.optical_sd_mm, r.range_mm);
  }
  return out;
}

Result<std::vector<DwellRecord>> read_dwell_records(const std::filesystem::path& path) {
  auto table = io::CsvTable::read(path);
  if (!table) return std::unexpected(table.error());
  auto columns = io::require_columns(*table, kDwellColumns);
  if (!columns) return std::unexpected(columns.error());
  const std::array<std::size_t, kDwellColumns.size()>& col = *columns;
  std::vector<DwellRecord> out;
  for (std::size_t row = 0; row < table->row_count(); ++row) {
    std::array<double, kDwellColumns.size()> v{};
    for (std::size_t i = 0; i < kDwellColumns.size(); ++i) {
      if (i == 1 || i == 2) continue;  // tool, sensor
      auto n = table->number(row, col[i]);
      if (!n) return std::unexpected(n.error());
      v[i] = *n;
    }
    DwellRecord r;
    r.dwell = static_cast<std::size_t>(v[0]);
    r.tool = table->cell(row, col[1]);
    r.sensor = table->cell(row, col[2]);
    r.t_start_s = v[3];
    r.t_end_s = v[4];
    r.em_samples = static_cast<std::size_t>(v[5]);
    r.optical_samples = static_cast<std::size_t>(v[6]);
    const auto pose_at = [&](std::size_t first) -> Result<Pose> {
      auto p = Pose::from_quaternion(Eigen::Quaterniond(v[first + 3], v[first + 4], v[first + 5], v[first + 6]),
                                     Eigen::Vector3d(v[first], v[first + 1], v[first + 2]), kTextRotationTolerance);
      if (!p) {
        return fail(ErrorCode::Parse, fmt::format("{}: line {}: {}..: {}", table->source_name(), table->line_of(row),
                                                  kDwellColumns[first], p.error().message));
      }
      return p;
    };
    auto em = pose_at(7);
    if (!em) return std::unexpected(em.error());
    auto opt = pose_at(14);
    if (!opt) return std::unexpected(opt.error());
    r.T_em_sensor = *em;
    r.T_opt_tool = *opt;
    r.em_sd_mm = v[21];
    r.em_rotation_sd_deg = v[22];
    r.optical_sd_mm = v[23];
    r.range_mm = v[24];
    if (r.tool.empty() || r.sensor.empty()) {
      return fail(ErrorCode::Parse, fmt::format("{}: line {}: tool and sensor must not be empty", table->source_name(),
                                                table->line_of(row)));
    }
    out.push_back(std::move(r));
  }
  return out;
}

}  // namespace hybridtrack::session
