#pragma once
/// An EM sensor recording made elsewhere (`detect`): CSV with a header row, one row per
/// sensor reading; extra columns are ignored; errors name the file, the line and the column.
///   required: t (s), sensor (name), x,y,z (sensor position in the device's frame, mm);
///   optional: qw,qx,qy,qz (R_frame_sensor, scalar first; all four columns or none) and
///     quality (the device's own error figure, e.g. NDI Aurora's RMS error).
/// Consecutive rows with the same t (exactly equal as numbers) form one frame; t must not
/// decrease and a sensor appears at most once per frame. x,y,z all empty or "nan" means
/// the sensor gave no reading in that frame (kept as an invalid reading, its qw..qz cells
/// ignored); on a valid row qw..qz all empty or "nan" means no orientation for that
/// reading (e.g. a 5-DOF sensor); an empty or "nan" quality means none. Quaternions must
/// be finite and of unit norm within kTextRotationTolerance; they are normalised.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstddef>
#include <filesystem>
#include <limits>
#include <span>
#include <string>
#include <vector>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/core/pose.hpp"
#include "hybridtrack/io/csv_table.hpp"

namespace hybridtrack::io {

/// One row of a recording: one sensor at one instant.
struct RecordedReading {
  std::size_t sensor = 0;                                     ///< index into `SensorRecording::sensor_names`
  bool valid = false;                                         ///< false: the device gave no reading (x,y,z empty/nan)
  Eigen::Vector3d p_mm = Eigen::Vector3d::Zero();             ///< sensor position in the device's frame (mm)
  bool has_orientation = false;                               ///< q is meaningful
  Eigen::Quaterniond q = Eigen::Quaterniond::Identity();      ///< R_frame_sensor (unit)
  double quality = std::numeric_limits<double>::quiet_NaN();  ///< device's error figure; NaN when none
  std::size_t line = 0;                                       ///< 1-based source line
};

/// The readings of one instant: `SensorRecording::readings[first, first + count)`.
struct RecordedFrame {
  double t_s = 0.0;  ///< measurement time (s)
  std::size_t first = 0;
  std::size_t count = 0;
};

/// A whole recording, rows in file order grouped into frames.
struct SensorRecording {
  std::vector<std::string> sensor_names;  ///< in order of first appearance
  std::vector<RecordedReading> readings;  ///< in file order
  std::vector<RecordedFrame> frames;      ///< in file (= time) order, each with count >= 1
  bool has_orientation = false;           ///< the file has the qw,qx,qy,qz columns
  bool has_quality = false;               ///< the file has a `quality` column

  /// The readings of one frame.
  [[nodiscard]] std::span<const RecordedReading> readings_of(const RecordedFrame& frame) const {
    return std::span<const RecordedReading>(readings).subspan(frame.first, frame.count);
  }
};

/// Reads a recording (see the file comment). Fails on a file with no data rows.
[[nodiscard]] Result<SensorRecording> read_sensor_recording(const std::filesystem::path& path);
[[nodiscard]] Result<SensorRecording> sensor_recording_from_table(const CsvTable& table);

}  // namespace hybridtrack::io
