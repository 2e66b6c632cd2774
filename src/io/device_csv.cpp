#include "hybridtrack/io/device_csv.hpp"

#include <fmt/format.h>

#include <array>
#include <charconv>
#include <cmath>
#include <cstddef>
#include <optional>
#include <string_view>

#include "csv_cells.hpp"

namespace hybridtrack::io {
namespace {

constexpr std::array<const char*, 3> kDeviceCsvPosition{"x", "y", "z"};
constexpr std::array<const char*, 4> kDeviceCsvRotation{"qw", "qx", "qy", "qz"};

/// Empty or "nan" (any case): no value. Cells come trimmed from `CsvTable`.
bool device_csv_blank(std::string_view cell) {
  return cell.empty() || (cell.size() == 3 && (cell[0] == 'n' || cell[0] == 'N') &&
                          (cell[1] == 'a' || cell[1] == 'A') && (cell[2] == 'n' || cell[2] == 'N'));
}

std::string device_csv_number(double v, int decimals) {
  return std::isfinite(v) ? fmt::format("{:.{}f}", v, decimals) : std::string();
}

}  // namespace

Result<std::vector<Sample>> device_csv_samples(const CsvTable& table, const DeviceCsvOptions& options) {
  const std::string& src = table.source_name();
  auto t_col = table.require_column("t");
  if (!t_col) return std::unexpected(t_col.error());
  auto sensor_col = table.require_column("sensor");
  if (!sensor_col) return std::unexpected(sensor_col.error());
  auto status_col = table.require_column("status");
  if (!status_col) return std::unexpected(status_col.error());
  auto p_cols = require_columns(table, kDeviceCsvPosition);
  if (!p_cols) return std::unexpected(p_cols.error());
  auto q_cols = require_columns(table, kDeviceCsvRotation);
  if (!q_cols) return std::unexpected(q_cols.error());
  const std::optional<std::size_t> quality_col = table.column("quality");
  if (table.row_count() == 0) {
    return fail(ErrorCode::InvalidArgument, fmt::format("{}: no data rows (only the header)", src));
  }

  std::vector<Sample> out;
  out.reserve(table.row_count());
  for (std::size_t r = 0; r < table.row_count(); ++r) {
    const std::size_t line = table.line_of(r);
    Sample s;
    s.device_id = options.device_id;
    s.source = options.source;

    if (table.cell(r, *t_col).empty()) {
      return fail(ErrorCode::Parse,
                  fmt::format("{}: line {}, column 't': empty (a row needs its time in s; decode of a "
                              "raw capture gives none)",
                              src, line));
    }
    auto t = table.number(r, *t_col);
    if (!t) return std::unexpected(t.error());
    if (!out.empty() && *t < out.back().time.device_s) {
      return fail(ErrorCode::Parse,
                  fmt::format("{}: line {}, column 't': {} s is earlier than {} s on line {} (t must not decrease)",
                              src, line, *t, out.back().time.device_s, table.line_of(r - 1)));
    }
    s.time.device_s = *t;
    s.time.host_s = *t;

    const std::string& sensor_text = table.cell(r, *sensor_col);
    std::uint32_t sensor = 0;
    const auto [end, ec] = std::from_chars(sensor_text.data(), sensor_text.data() + sensor_text.size(), sensor);
    if (sensor_text.empty() || ec != std::errc{} || end != sensor_text.data() + sensor_text.size()) {
      return fail(ErrorCode::Parse, fmt::format("{}: line {}, column 'sensor': '{}' is not an unsigned 32-bit integer",
                                                src, line, sensor_text));
    }
    s.sensor_id = sensor;

    const std::string& status_text = table.cell(r, *status_col);
    const std::optional<TrackingStatus> status = parse_tracking_status(status_text);
    if (!status) {
      return fail(ErrorCode::Parse,
                  fmt::format("{}: line {}, column 'status': '{}' is not a status (OK, INVALID, MISSING, "
                              "OUT_OF_VOLUME, DISTORTED, STALE, UNCERTAIN)",
                              src, line, status_text));
    }
    s.status = *status;

    std::size_t blank = 0;
    for (const std::size_t c : *p_cols) blank += device_csv_blank(table.cell(r, c)) ? 1 : 0;
    for (const std::size_t c : *q_cols) blank += device_csv_blank(table.cell(r, c)) ? 1 : 0;
    if (blank == 0) {
      auto p = detail::vector_at(table, r, *p_cols);
      if (!p) return std::unexpected(p.error());
      auto q = detail::quaternion_at(table, r, *q_cols);
      if (!q) return std::unexpected(q.error());
      auto pose = Pose::from_quaternion(*q, *p, kTextRotationTolerance);
      if (!pose) return std::unexpected(pose.error().with_context(fmt::format("{}: line {}", src, line)));
      s.pose = *pose;
    } else if (blank != 7) {
      return fail(ErrorCode::Parse,
                  fmt::format("{}: line {}, columns 'x'..'qz': {} of the 7 pose cells are empty (all filled is a pose, "
                              "all empty none; a position without orientation cannot be a Sample)",
                              src, line, blank));
    } else if (s.status == TrackingStatus::Ok) {
      return fail(ErrorCode::Parse,
                  fmt::format("{}: line {}, columns 'x'..'qz': empty, but the status is OK (an OK row needs its pose)",
                              src, line));
    }

    if (quality_col && !device_csv_blank(table.cell(r, *quality_col))) {
      auto quality = table.number(r, *quality_col);
      if (!quality) return std::unexpected(quality.error());
      s.device_quality = *quality;
    }
    out.push_back(s);
  }
  return out;
}

Result<std::vector<Sample>> read_device_csv(const std::filesystem::path& path, const DeviceCsvOptions& options) {
  auto table = CsvTable::read(path);
  if (!table) return std::unexpected(table.error());
  return device_csv_samples(*table, options);
}

std::string format_device_csv(std::span<const Sample> samples, bool header) {
  std::string out = header ? "t,sensor,status,x,y,z,qw,qx,qy,qz,quality\n" : "";
  for (const Sample& s : samples) {
    out += fmt::format("{:.9f},{},{}", s.time.device_s, s.sensor_id, to_string(s.status));
    if (s.status == TrackingStatus::Missing || s.status == TrackingStatus::Invalid) {
      out += ",,,,,,,";
    } else {
      const Eigen::Vector3d& p = s.pose.translation();
      const Eigen::Quaterniond& q = s.pose.rotation();
      out += fmt::format(",{:.6f},{:.6f},{:.6f},{:.9f},{:.9f},{:.9f},{:.9f}", p.x(), p.y(), p.z(), q.w(), q.x(), q.y(),
                         q.z());
    }
    out += "," + device_csv_number(s.device_quality, 6) + "\n";
  }
  return out;
}

}  // namespace hybridtrack::io
