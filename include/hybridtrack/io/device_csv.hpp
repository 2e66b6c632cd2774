#pragma once
/// One device's recording as CSV, the layout `hybridtrack decode` prints, read back as
/// `Sample`s so a decoded capture can be replayed (see docs/file-formats.md).
///
/// Columns (by name, any order; others such as decode's `line` and `note` are ignored):
///   required: t (s, the device's clock), sensor (unsigned integer: bird, port handle or
///     tool index), status (a `TrackingStatus` name as `to_string` prints it: OK, MISSING,
///     INVALID, OUT_OF_VOLUME, ...; case-insensitive), x,y,z (T_device_sensor translation,
///     mm), qw,qx,qy,qz (its rotation, unit quaternion scalar first);
///   optional: quality (the device's own error figure; empty means none).
/// x..qz are either all filled (a pose) or all empty (no pose, allowed only for a status
/// other than OK). Rows are in time order: t never decreases.

#include <cstdint>
#include <filesystem>
#include <span>
#include <string>
#include <vector>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/core/sample.hpp"
#include "hybridtrack/io/csv_table.hpp"

namespace hybridtrack::io {

/// Who the samples of a device CSV belong to.
struct DeviceCsvOptions {
  std::uint32_t device_id = 0;   ///< `Sample::device_id` of every row
  Source source = Source::None;  ///< `Sample::source` of every row (the file does not say)
};

/// Reads a device CSV into samples in file (= time) order: time.device_s = time.host_s = t,
/// sensor_id = sensor, pose = the row's pose (identity when it has none), device_quality =
/// quality (NaN when empty or absent), error_mm +Inf (unknown). Fails (`Io`) when the file
/// cannot be read, (`NotFound`) on a missing column, (`Parse`) naming the file, the line, the
/// column and the value on: an empty or non-numeric t (decode of a raw capture has no times:
/// such a file cannot be replayed), t smaller than the row before, a sensor that is not an
/// unsigned 32-bit integer, an unknown status, a pose only partly filled (e.g. a position
/// without orientation), no pose on an OK row, a quaternion whose norm is not 1 within
/// kTextRotationTolerance; (`InvalidArgument`) on a file with no data rows.
[[nodiscard]] Result<std::vector<Sample>> read_device_csv(const std::filesystem::path& path,
                                                          const DeviceCsvOptions& options = {});

/// The same from a parsed table (its source name prefixes the errors).
[[nodiscard]] Result<std::vector<Sample>> device_csv_samples(const CsvTable& table,
                                                             const DeviceCsvOptions& options = {});

/// Samples as device CSV text with the header `t,sensor,status,x,y,z,qw,qx,qy,qz,quality`
/// (t to 1e-9 s, positions to 1e-6 mm, quaternions to 1e-9; pose cells empty for rows
/// whose status is Missing or Invalid; quality empty when NaN). `read_device_csv` reads it
/// back; device_id, source and error_mm are not written. `header` false: the rows only (to
/// append to a file being written).
[[nodiscard]] std::string format_device_csv(std::span<const Sample> samples, bool header = true);

}  // namespace hybridtrack::io
