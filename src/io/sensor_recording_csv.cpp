#include "hybridtrack/io/sensor_recording_csv.hpp"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <array>
#include <cctype>
#include <cmath>
#include <optional>
#include <string_view>

#include "csv_cells.hpp"

namespace hybridtrack::io {
namespace {

using detail::quaternion_at;
using detail::vector_at;

constexpr std::array<const char*, 3> kPosition{"x", "y", "z"};
constexpr std::array<const char*, 4> kRotation{"qw", "qx", "qy", "qz"};

/// An empty cell or "nan" (any case): no value. Cells come trimmed from `CsvTable`.
bool is_missing(std::string_view cell) {
  if (cell.empty()) return true;
  if (cell.size() != 3) return false;
  return std::tolower(static_cast<unsigned char>(cell[0])) == 'n' &&
         std::tolower(static_cast<unsigned char>(cell[1])) == 'a' &&
         std::tolower(static_cast<unsigned char>(cell[2])) == 'n';
}

/// How many of the cells `cols` of `row` are missing.
template <std::size_t N>
std::size_t missing_count(const CsvTable& t, std::size_t row, const std::array<std::size_t, N>& cols) {
  return static_cast<std::size_t>(
      std::count_if(cols.begin(), cols.end(), [&](std::size_t c) { return is_missing(t.cell(row, c)); }));
}

/// "'a', 'b', 'c'": the cells `cols` of `row`, quoted.
template <std::size_t N>
std::string quoted_cells(const CsvTable& t, std::size_t row, const std::array<std::size_t, N>& cols) {
  std::string out;
  for (std::size_t k = 0; k < N; ++k) out += fmt::format("{}'{}'", k == 0 ? "" : ", ", t.cell(row, cols[k]));
  return out;
}

}  // namespace

Result<SensorRecording> sensor_recording_from_table(const CsvTable& table) {
  const std::string& src = table.source_name();
  auto t_col = table.require_column("t");
  if (!t_col) return std::unexpected(t_col.error());
  auto sensor_col = table.require_column("sensor");
  if (!sensor_col) return std::unexpected(sensor_col.error());
  std::array<std::size_t, 3> p_cols{};
  for (std::size_t k = 0; k < 3; ++k) {
    auto c = table.require_column(kPosition[k]);
    if (!c) return std::unexpected(c.error());
    p_cols[k] = *c;
  }
  std::array<std::size_t, 4> q_cols{};
  std::vector<std::string> q_present;
  std::vector<std::string> q_absent;
  for (std::size_t k = 0; k < 4; ++k) {
    if (const auto c = table.column(kRotation[k])) {
      q_cols[k] = *c;
      q_present.emplace_back(fmt::format("'{}'", kRotation[k]));
    } else {
      q_absent.emplace_back(fmt::format("'{}'", kRotation[k]));
    }
  }
  if (!q_present.empty() && !q_absent.empty()) {
    return fail(ErrorCode::NotFound,
                fmt::format("{}: has orientation column(s) {} but not {}: give all four of qw,qx,qy,qz or none", src,
                            fmt::join(q_present, ", "), fmt::join(q_absent, ", ")));
  }
  const std::optional<std::size_t> quality_col = table.column("quality");
  if (table.row_count() == 0) {
    return fail(ErrorCode::InvalidArgument, fmt::format("{}: no data rows (only the header)", src));
  }

  SensorRecording rec;
  rec.has_orientation = q_absent.empty();
  rec.has_quality = quality_col.has_value();
  rec.readings.reserve(table.row_count());
  for (std::size_t r = 0; r < table.row_count(); ++r) {
    const std::size_t line = table.line_of(r);
    auto t = table.number(r, *t_col);
    if (!t) return std::unexpected(t.error());
    const std::string& name = table.cell(r, *sensor_col);
    if (name.empty()) {
      return fail(ErrorCode::Parse, fmt::format("{}: line {}, column 'sensor': the sensor name is empty", src, line));
    }
    if (!rec.frames.empty() && *t < rec.frames.back().t_s) {
      const RecordedReading& previous = rec.readings.back();
      return fail(ErrorCode::Parse,
                  fmt::format("{}: line {}, column 't': {} s is earlier than {} s on line {} (t must not decrease)",
                              src, line, *t, rec.frames.back().t_s, previous.line));
    }
    if (rec.frames.empty() || *t != rec.frames.back().t_s) {
      rec.frames.push_back(RecordedFrame{*t, rec.readings.size(), 0});
    }
    RecordedFrame& frame = rec.frames.back();

    RecordedReading reading;
    reading.line = line;
    const auto known = std::find(rec.sensor_names.begin(), rec.sensor_names.end(), name);
    reading.sensor = static_cast<std::size_t>(known - rec.sensor_names.begin());
    if (known == rec.sensor_names.end()) rec.sensor_names.push_back(name);
    for (std::size_t i = frame.first; i < frame.first + frame.count; ++i) {
      if (rec.readings[i].sensor == reading.sensor) {
        return fail(ErrorCode::Parse,
                    fmt::format("{}: line {}: sensor '{}' appears twice in the frame at t = {} s (also on line {})",
                                src, line, name, frame.t_s, rec.readings[i].line));
      }
    }

    const std::size_t p_missing = missing_count(table, r, p_cols);
    if (p_missing == 0) {
      auto p = vector_at(table, r, p_cols);
      if (!p) return std::unexpected(p.error());
      reading.valid = true;
      reading.p_mm = *p;
    } else if (p_missing != 3) {
      return fail(ErrorCode::Parse,
                  fmt::format("{}: line {}, columns 'x','y','z': {} mixes numbers with empty/nan cells (all three "
                              "empty or nan means no reading)",
                              src, line, quoted_cells(table, r, p_cols)));
    }
    if (reading.valid && rec.has_orientation) {
      const std::size_t q_missing = missing_count(table, r, q_cols);
      if (q_missing == 0) {
        auto q = quaternion_at(table, r, q_cols);
        if (!q) return std::unexpected(q.error());
        reading.has_orientation = true;
        reading.q = *q;
      } else if (q_missing != 4) {
        return fail(ErrorCode::Parse,
                    fmt::format("{}: line {}, columns 'qw'..'qz': {} mixes numbers with empty/nan cells (all four "
                                "empty or nan means no orientation)",
                                src, line, quoted_cells(table, r, q_cols)));
      }
    }
    if (quality_col && !is_missing(table.cell(r, *quality_col))) {
      auto quality = table.number(r, *quality_col);
      if (!quality) return std::unexpected(quality.error());
      reading.quality = *quality;
    }
    rec.readings.push_back(reading);
    ++frame.count;
  }
  return rec;
}

Result<SensorRecording> read_sensor_recording(const std::filesystem::path& path) {
  auto table = CsvTable::read(path);
  if (!table) return std::unexpected(table.error());
  return sensor_recording_from_table(*table);
}

}  // namespace hybridtrack::io
