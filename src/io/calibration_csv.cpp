#include "hybridtrack/io/calibration_csv.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <optional>

#include <fmt/format.h>
#include <fmt/ranges.h>

#include "csv_cells.hpp"

namespace hybridtrack::io {
namespace {

using detail::quaternion_at;
using detail::vector_at;

/// Column indices of a group of names when every one is present, else nullopt.
template <std::size_t N>
std::optional<std::array<std::size_t, N>> optional_columns(const CsvTable& table,
                                                          const std::array<const char*, N>& names) {
  std::array<std::size_t, N> cols{};
  for (std::size_t k = 0; k < N; ++k) {
    const auto c = table.column(names[k]);
    if (!c) return std::nullopt;
    cols[k] = *c;
  }
  return cols;
}


constexpr std::array<const char*, 3> kEmPosition{"em_x", "em_y", "em_z"};
constexpr std::array<const char*, 3> kOptPosition{"opt_x", "opt_y", "opt_z"};
constexpr std::array<const char*, 4> kEmRotation{"em_qw", "em_qx", "em_qy", "em_qz"};
constexpr std::array<const char*, 4> kOptRotation{"opt_qw", "opt_qx", "opt_qy", "opt_qz"};

}  // namespace

Result<CalibrationPairs> calibration_pairs_from_table(const CsvTable& table, const PairSelection& select) {
  const std::vector<std::string>& sensors = select.sensors;
  const bool by_time = std::isfinite(select.t_from_s) || std::isfinite(select.t_to_s);
  const std::optional<std::size_t> t_col = table.column("t");
  if (by_time && !t_col) {
    return fail(ErrorCode::NotFound,
                fmt::format("{}: rows are to be selected by time but the file has no 't' column", table.source_name()));
  }
  auto em = require_columns(table, kEmPosition);
  if (!em) return std::unexpected(em.error());
  auto opt = require_columns(table, kOptPosition);
  if (!opt) return std::unexpected(opt.error());
  const auto em_q = optional_columns(table, kEmRotation);
  const auto opt_q = optional_columns(table, kOptRotation);
  const bool with_orientation = em_q && opt_q;
  const std::optional<std::size_t> sensor_col = table.column("sensor");
  if (!sensors.empty() && !sensor_col) {
    return fail(ErrorCode::NotFound,
                fmt::format("{}: rows are to be selected by sensor but the file has no 'sensor' column",
                            table.source_name()));
  }
  CalibrationPairs pairs;
  for (std::size_t r = 0; r < table.row_count(); ++r) {
    if (!sensors.empty() && std::find(sensors.begin(), sensors.end(), table.cell(r, *sensor_col)) == sensors.end()) {
      continue;
    }
    if (by_time) {
      auto t = table.number(r, *t_col);
      if (!t) return std::unexpected(t.error());
      if (*t < select.t_from_s || *t > select.t_to_s) continue;
    }
    auto p_em = vector_at(table, r, *em);
    if (!p_em) return std::unexpected(p_em.error());
    auto p_opt = vector_at(table, r, *opt);
    if (!p_opt) return std::unexpected(p_opt.error());
    if (with_orientation) {
      auto q_em = quaternion_at(table, r, *em_q);
      if (!q_em) return std::unexpected(q_em.error());
      auto q_opt = quaternion_at(table, r, *opt_q);
      if (!q_opt) return std::unexpected(q_opt.error());
      pairs.q_em.push_back(*q_em);
      pairs.q_opt.push_back(*q_opt);
    }
    pairs.p_em.push_back(*p_em);
    pairs.p_opt.push_back(*p_opt);
    if (sensor_col) pairs.sensor.push_back(table.cell(r, *sensor_col));
    pairs.line.push_back(table.line_of(r));
  }
  if (pairs.size() == 0) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("{}: no calibration pairs{}{}", table.source_name(),
                            sensors.empty() ? "" : fmt::format(" for sensor(s) {}", fmt::join(sensors, ", ")),
                            by_time ? fmt::format(" with t in [{}, {}] s", select.t_from_s, select.t_to_s) : ""));
  }
  return pairs;
}

Result<CalibrationPairs> read_calibration_pairs(const std::filesystem::path& path, const PairSelection& select) {
  auto table = CsvTable::read(path);
  if (!table) return std::unexpected(table.error());
  return calibration_pairs_from_table(*table, select);
}

Result<EmReadings> em_readings_from_table(const CsvTable& table) {
  auto t_col = table.require_column("t");
  if (!t_col) return std::unexpected(t_col.error());
  auto em = require_columns(table, kEmPosition);
  if (!em) return std::unexpected(em.error());
  const auto em_q = optional_columns(table, kEmRotation);
  EmReadings out;
  for (std::size_t r = 0; r < table.row_count(); ++r) {
    auto t = table.number(r, *t_col);
    if (!t) return std::unexpected(t.error());
    auto p = vector_at(table, r, *em);
    if (!p) return std::unexpected(p.error());
    if (em_q) {
      auto q = quaternion_at(table, r, *em_q);
      if (!q) return std::unexpected(q.error());
      out.q_em.push_back(*q);
    }
    out.t_s.push_back(*t);
    out.p_em.push_back(*p);
    out.line.push_back(table.line_of(r));
  }
  return out;
}

Result<EmReadings> read_em_readings(const std::filesystem::path& path) {
  auto table = CsvTable::read(path);
  if (!table) return std::unexpected(table.error());
  return em_readings_from_table(*table);
}

Result<HandEyePairs> hand_eye_pairs_from_table(const CsvTable& table) {
  auto em = require_columns(table, kEmPosition);
  if (!em) return std::unexpected(em.error());
  auto em_q = require_columns(table, kEmRotation);
  if (!em_q) return std::unexpected(em_q.error());
  auto opt = require_columns(table, kOptPosition);
  if (!opt) return std::unexpected(opt.error());
  auto opt_q = require_columns(table, kOptRotation);
  if (!opt_q) return std::unexpected(opt_q.error());
  HandEyePairs out;
  for (std::size_t r = 0; r < table.row_count(); ++r) {
    auto p_em = vector_at(table, r, *em);
    if (!p_em) return std::unexpected(p_em.error());
    auto q_em = quaternion_at(table, r, *em_q);
    if (!q_em) return std::unexpected(q_em.error());
    auto p_opt = vector_at(table, r, *opt);
    if (!p_opt) return std::unexpected(p_opt.error());
    auto q_opt = quaternion_at(table, r, *opt_q);
    if (!q_opt) return std::unexpected(q_opt.error());
    auto B = Pose::from_quaternion(*q_em, *p_em);
    auto A = Pose::from_quaternion(*q_opt, *p_opt);
    if (!A || !B) {
      return fail(ErrorCode::Parse, fmt::format("{}: line {}: {}", table.source_name(), table.line_of(r),
                                                (!A ? A.error() : B.error()).message));
    }
    out.T_em_sensor.push_back(*B);
    out.T_opt_marker.push_back(*A);
    out.line.push_back(table.line_of(r));
  }
  return out;
}

Result<HandEyePairs> read_hand_eye_pairs(const std::filesystem::path& path) {
  auto table = CsvTable::read(path);
  if (!table) return std::unexpected(table.error());
  return hand_eye_pairs_from_table(*table);
}

}  // namespace hybridtrack::io
