#pragma once
/// A series of tool poses from any of the supported sources, for pivot calibration and
/// other offline tools:
///  - a CSV with a header and columns `tx,ty,tz,qw,qx,qy,qz` (mm; quaternion scalar
///    first), or 16 columns `m00,m01,...,m33` (row-major 4x4), optional `t` (s) and
///    `status` (an unusable status skips the row);
///  - a folder of text files, each holding one 4x4 row-major matrix (16 numbers), taken
///    in file-name order;
///  - a PLUS sequence metafile (`.mha`/`.igs.mha`), one named transform
///    (`--transform StylusToTracker`), frames whose status is not OK skipped.

#include <cstddef>
#include <filesystem>
#include <limits>
#include <string>
#include <vector>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/core/pose.hpp"
#include "hybridtrack/io/csv_table.hpp"

namespace hybridtrack::io {

/// One pose of a series: `T_tracker_tool` (mm), its time (s, NaN when unknown) and the
/// index of the row, file or frame it came from.
struct TimedPose {
  Pose T_tracker_tool;
  double time_s = std::numeric_limits<double>::quiet_NaN();
  std::size_t source_index = 0;
};

/// The usable poses of a source and how many entries were skipped as not OK.
struct PoseSeries {
  std::vector<TimedPose> poses;
  std::size_t skipped = 0;  ///< entries whose status was not OK (or whose matrix was invalid in a sequence file)
  std::string transform_name;  ///< the sequence-file transform used, empty otherwise
};

/// Options of `read_pose_series`.
struct PoseSeriesOptions {
  /// Sequence files: the transform to read; empty picks the only one, or fails listing them.
  std::string transform_name;
};

/// Poses from a CSV table (see the file comment). Rotations are accepted to
/// `kTextRotationTolerance` and re-orthonormalised; a worse one is an error naming the line.
[[nodiscard]] Result<PoseSeries> pose_series_from_table(const CsvTable& table);

/// One 4x4 row-major matrix from the text of a matrix file (16 numbers separated by blanks).
[[nodiscard]] Result<Pose> parse_matrix_text(std::string_view text, const std::string& source_name);

/// Reads a series from a CSV file, a folder of matrix files or a sequence file, chosen by
/// what `path` is (folder) or its extension (`.mha`, else CSV).
[[nodiscard]] Result<PoseSeries> read_pose_series(const std::filesystem::path& path,
                                                  const PoseSeriesOptions& options = {});

/// Writes poses as CSV `t,tx,ty,tz,qw,qx,qy,qz` (the round trip of the CSV reader).
[[nodiscard]] Result<void> write_pose_series_csv(const std::filesystem::path& path, const PoseSeries& series);

}  // namespace hybridtrack::io
