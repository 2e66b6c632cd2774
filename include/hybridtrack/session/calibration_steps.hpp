#pragma once
/// The analysis steps of `hybridtrack calibrate-session` on a collection folder (`collect`'s
/// dwell records and device files), each a plain function with a report of what it found:
///   1. `calibrate_tool_sensors`: hand-eye calibration (AX = YB) per EM sensor over its dwells
///      -> each sensor's T_tool_sensor, written into copies of the tool definitions;
///   2. `dwell_calibration_pairs`: per dwell of a calibrated sensor, its EM reading beside
///      T_opt_tool T_tool_sensor (the pairs `field::calibrate` fits: paper eqs. 1-3);
///   3. `held_out_cells`: where the calibration is weak: each coverage cell held out in turn
///      and predicted by a calibration made without it (spatially resolved cross-validation);
///   4. `em_latency_between_dwells`: the EM latency against the optical by temporal
///      calibration of the motion between dwells (`registration::align_clocks`).

#include <cstddef>
#include <limits>
#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <tuple>
#include <vector>

#include "hybridtrack/core/pose.hpp"
#include "hybridtrack/core/sample.hpp"
#include "hybridtrack/core/tool_definition.hpp"
#include "hybridtrack/field/calibrate.hpp"
#include "hybridtrack/io/calibration_csv.hpp"
#include "hybridtrack/registration/clock_alignment.hpp"
#include "hybridtrack/session/collector.hpp"

namespace hybridtrack::session {

/// One sensor's hand-eye calibration.
struct SensorHandEye {
  std::string tool, sensor;
  std::size_t dwells = 0, rejected = 0;
  double position_residual_rms_mm = std::numeric_limits<double>::quiet_NaN();
  double position_residual_max_mm = std::numeric_limits<double>::quiet_NaN();
  double rotation_residual_median_deg = std::numeric_limits<double>::quiet_NaN();
  double rotation_spread_deg = 0.0;  ///< of the tool over the dwells
  bool usable = false;
  std::string degeneracy;  ///< why not usable
};

/// Step 1's result.
struct ToolSensorCalibration {
  std::vector<ToolDefinition> tools;  ///< the given tools, each calibrated sensor's T_tool_sensor measured
  std::vector<SensorHandEye> sensors;  ///< every sensor solved (in tool and sensor order)
  std::vector<std::string> calibrated_tools;  ///< tools all of whose sensors were calibrated
  std::map<std::string, Pose> T_tool_sensor;  ///< "tool/sensor" -> the measured pose
  std::vector<std::string> problems;          ///< one line per sensor that could not be calibrated
  [[nodiscard]] bool usable() const { return !calibrated_tools.empty(); }
};

/// Step 1 over the tools with an optical part and EM sensors; `provenance` starts each
/// measured sensor's provenance ("calibrate-session DIR (2026-12-24T20:00:00Z)"). 5-DOF
/// sensors and sensors with fewer than 3 dwells are problems, not errors.
[[nodiscard]] ToolSensorCalibration calibrate_tool_sensors(const std::vector<ToolDefinition>& tools,
                                                           const std::vector<DwellRecord>& records,
                                                           std::string_view provenance);

/// Step 2: the calibration pairs of the calibrated tools' dwells (`sensor` "tool/sensor",
/// `line` the record's line in dwells.csv); `record` gets each pair's record index.
[[nodiscard]] io::CalibrationPairs dwell_calibration_pairs(const std::vector<DwellRecord>& records,
                                                           const ToolSensorCalibration& calibrated,
                                                           std::vector<std::size_t>* record = nullptr);

/// One coverage cell held out (step 3).
struct CellCheck {
  std::tuple<int, int, int> cell;  ///< index of the cell: floor(p_opt / cell_mm)
  Eigen::Vector3d centre_mm = Eigen::Vector3d::Zero();  ///< its centre (optical frame, mm)
  std::size_t pairs = 0;
  std::size_t predicted = 0;  ///< pairs inside the volume of the calibration made without the cell
  double mean_mm = std::numeric_limits<double>::quiet_NaN();  ///< held-out error of those (mm)
  double max_mm = std::numeric_limits<double>::quiet_NaN();
};

/// Step 3: every cell of `cell_mm` (optical frame) holding pairs, held out and predicted by
/// `field::calibrate(rest, options)` (not robust). Sorted by held-out max error, largest
/// first; cells that could not be predicted last. Empty with fewer than 3 cells.
[[nodiscard]] std::vector<CellCheck> held_out_cells(const io::CalibrationPairs& pairs,
                                                    const field::CalibrateOptions& options, double cell_mm);

/// Step 4's result: the best alignment over the calibrated tools (the one whose motion was
/// the most varied), or why there is none.
struct LatencyBetweenDwells {
  std::optional<registration::ClockAlignmentReport> best;  ///< offset_s: EM minus optical latency (s)
  std::string why_not = "no tool moved enough";
};

/// Step 4 on the collection's device files (one host clock): per calibrated tool with an
/// optical part, its first sensor's EM positions against T_opt_tool T_tool_sensor.
[[nodiscard]] LatencyBetweenDwells em_latency_between_dwells(const std::vector<Sample>& optical,
                                                            const std::vector<Sample>& em,
                                                            const ToolSensorCalibration& calibrated);

}  // namespace hybridtrack::session
