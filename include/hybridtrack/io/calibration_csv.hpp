#pragma once
/// The CSV inputs of the calibration commands (docs/file-formats.md). Each has a header
/// row; extra columns are ignored; errors name the file, the line and the column.
///   calibration pairs (`calibrate`, `evaluate`): em_x,em_y,em_z (EM frame, mm) and
///     opt_x,opt_y,opt_z (the same point in the optical frame, mm); optional
///     em_qw,em_qx,em_qy,em_qz and opt_qw,opt_qx,opt_qy,opt_qz (sensor orientation in each
///     frame, scalar first; used only when all eight are present); optional `sensor`.
///   EM readings (`correct`): t (s), em_x,em_y,em_z (mm), optional em_qw..em_qz.
///   hand-eye pose pairs (`handeye`): em_x..em_z,em_qw..em_qz (EM sensor pose in the EM
///     frame) and opt_x..opt_z,opt_qw..opt_qz (the optical marker's pose in the optical
///     frame), one row per static pose.
/// Quaternions must be finite and of unit norm within kTextRotationTolerance.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstddef>
#include <filesystem>
#include <limits>
#include <string>
#include <vector>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/core/pose.hpp"
#include "hybridtrack/io/csv_table.hpp"

namespace hybridtrack::io {

/// Calibration pairs paired by index.
struct CalibrationPairs {
  std::vector<Eigen::Vector3d> p_em;       ///< measured EM position (EM frame, mm)
  std::vector<Eigen::Vector3d> p_opt;      ///< reference position of the same point (optical frame, mm)
  std::vector<Eigen::Quaterniond> q_em;    ///< measured R_em_sensor; empty without orientations
  std::vector<Eigen::Quaterniond> q_opt;   ///< reference R_opt_sensor; empty without orientations
  std::vector<std::string> sensor;         ///< per row; empty without a `sensor` column
  std::vector<std::size_t> line;           ///< 1-based source line of each row

  [[nodiscard]] std::size_t size() const { return p_em.size(); }
  [[nodiscard]] bool has_orientation() const { return !q_em.empty(); }
};

/// Which rows of a pairs file to use.
struct PairSelection {
  std::vector<std::string> sensors;  ///< non-empty: only rows whose `sensor` cell is one of these
  double t_from_s = -std::numeric_limits<double>::infinity();  ///< finite: only rows with t >= this
  double t_to_s = std::numeric_limits<double>::infinity();     ///< finite: only rows with t <= this
};

/// Reads calibration pairs, keeping the rows `select` names (a sensor selection needs a
/// `sensor` column, a time range a `t` column). Fails on no rows left.
[[nodiscard]] Result<CalibrationPairs> read_calibration_pairs(const std::filesystem::path& path,
                                                              const PairSelection& select = {});
[[nodiscard]] Result<CalibrationPairs> calibration_pairs_from_table(const CsvTable& table,
                                                                    const PairSelection& select = {});

/// EM readings to correct.
struct EmReadings {
  std::vector<double> t_s;
  std::vector<Eigen::Vector3d> p_em;     ///< EM frame, mm
  std::vector<Eigen::Quaterniond> q_em;  ///< R_em_sensor; empty without em_q* columns
  std::vector<std::size_t> line;
};

[[nodiscard]] Result<EmReadings> read_em_readings(const std::filesystem::path& path);
[[nodiscard]] Result<EmReadings> em_readings_from_table(const CsvTable& table);

/// Hand-eye pose pairs A_i = T_opt_marker,i, B_i = T_em_sensor,i.
struct HandEyePairs {
  std::vector<Pose> T_em_sensor;
  std::vector<Pose> T_opt_marker;
  std::vector<std::size_t> line;
};

[[nodiscard]] Result<HandEyePairs> read_hand_eye_pairs(const std::filesystem::path& path);
[[nodiscard]] Result<HandEyePairs> hand_eye_pairs_from_table(const CsvTable& table);

}  // namespace hybridtrack::io
