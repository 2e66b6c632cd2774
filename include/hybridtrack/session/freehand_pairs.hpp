#pragma once
/// Calibration pairs from free-hand motion, made from the devices' samples alone (no dwells,
/// no scripted phases): each Ok EM reading of a sensor on a tool with a marker beside the
/// tool's optical pose at the same instant (interpolated between the two Ok optical frames
/// that bracket it, both clocks corrected by the given latencies) times the sensor's
/// T_tool_sensor, kept only while the sensor point moves slowly, so that an error in the
/// latencies costs little (20 mm/s x 5 ms = 0.1 mm), and only once the point has moved on
/// from the sensor's last pair, so that a tool lying still does not outweigh the sweep.

#include <vector>

#include "hybridtrack/core/sample.hpp"
#include "hybridtrack/core/tool_definition.hpp"
#include "hybridtrack/io/calibration_csv.hpp"

namespace hybridtrack::session {

struct FreehandPairOptions {
  double optical_latency_s = 0.0;      ///< host receive minus measurement time of the optics (s)
  double em_latency_s = 0.0;           ///< of the EM tracker (s)
  double max_speed_mm_s = 20.0;        ///< of the sensor point, over `speed_span_s` of optical frames
  double max_angular_speed_deg_s = 10.0;
  double speed_span_s = 0.2;           ///< time between the two optical frames speeds are taken over (s)
  double min_spacing_mm = 2.0;         ///< from the sensor's last pair (optical frame)
  double max_frame_gap_s = 0.1;        ///< optical frames further apart do not bracket a reading (s)
};

/// The pairs, `sensor` "tool/sensor" and `line` the EM sample's index in `em`. Tools
/// without a marker or sensors, and sensors without orientation, are skipped.
[[nodiscard]] io::CalibrationPairs freehand_pairs(const std::vector<Sample>& optical, const std::vector<Sample>& em,
                                                  const std::vector<ToolDefinition>& tools,
                                                  const FreehandPairOptions& options = {});

}  // namespace hybridtrack::session
