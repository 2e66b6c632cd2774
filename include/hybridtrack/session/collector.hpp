#pragma once
/// The analysis behind `hybridtrack collect`: from the live samples of the configured tools'
/// optical markers and EM sensors it finds the dwells (`DwellDetector`), averages each into a
/// calibration record per EM sensor (the sensor's mean pose in the EM frame beside its tool's
/// mean pose in the optical frame, with their jitter), and tracks what a calibration still
/// needs: dwells, coverage of the working volume (cells of `cell_mm` holding a dwell), the
/// rotation spread hand-eye calibration needs, and the jitter measured so far.
///
/// Samples carry the tool-file channels as sensor ids (optical: the tool's channel; EM: the
/// sensor's). Times are the session clock (s).

#include <cstddef>
#include <cstdint>
#include <map>
#include <string>
#include <tuple>
#include <vector>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/core/pose.hpp"
#include "hybridtrack/core/sample.hpp"
#include "hybridtrack/core/tool_definition.hpp"
#include "hybridtrack/session/dwell_detector.hpp"

namespace hybridtrack::session {

/// What a collection aims for (defaults fit a hand-held marker over a 300 mm volume).
struct CollectTargets {
  std::size_t dwells = 40;            ///< calibration records (dwells) per tool with EM, >= 1
  std::size_t cells = 12;             ///< distinct cells of the volume holding a dwell, >= 1
  double rotation_spread_deg = 30.0;  ///< largest angle of a dwell's rotation from their mean, per tool
  double cell_mm = 50.0;              ///< coverage cell edge (mm), > 0
};

struct CollectOptions {
  DwellOptions dwell;
  CollectTargets targets;
  std::size_t min_samples = 5;  ///< samples of each device a dwell needs to become a record
};

/// One dwell of one EM sensor: the averaged poses a calibration pair and a hand-eye row are
/// made from.
struct DwellRecord {
  std::size_t dwell = 0;  ///< dwell number (from 0, in the order they ended)
  std::string tool;
  std::string sensor;
  double t_start_s = 0.0, t_end_s = 0.0;
  std::size_t em_samples = 0, optical_samples = 0;
  Pose T_em_sensor;  ///< mean EM sensor pose in the EM frame (mm)
  Pose T_opt_tool;   ///< mean optical pose of the tool in the optical frame (mm)
  double em_sd_mm = 0.0;        ///< per-axis position jitter of the EM sensor (RMS of the axes' sd, mm)
  double em_rotation_sd_deg = 0.0;  ///< its orientation jitter (RMS angle from the mean, deg)
  double optical_sd_mm = 0.0;   ///< per-axis position jitter of the marker origin (mm)
  double range_mm = 0.0;        ///< distance of the sensor from the EM emitter (|p_em|, mm)
};

/// Where a collection stands.
struct CollectProgress {
  std::size_t dwells = 0;           ///< dwells that made records (fewest over the tools with EM)
  std::size_t cells = 0;            ///< distinct coverage cells holding a dwell
  double rotation_spread_deg = 0.0;  ///< smallest over the tools with EM
  double em_jitter_median_mm = 0.0;  ///< median per-axis EM jitter over the records; NaN: none
  double optical_jitter_median_mm = 0.0;
  bool holding = false;             ///< a tool is being held still now
  double share = 0.0;               ///< in [0, 1]: how far towards every target
  [[nodiscard]] bool done() const { return share >= 1.0; }
  std::string missing;              ///< what is still needed, in words; empty when done
};

/// See the file comment. Not thread-safe: one thread pushes, and reads between pushes.
class Collector {
 public:
  /// Checks the tools (`validate_tool_set`; at least one with both an optical part and an EM
  /// sensor) and the targets; the message names what is wrong.
  [[nodiscard]] static Result<Collector> create(std::vector<ToolDefinition> tools, const CollectOptions& options = {});

  /// Feeds one sample of either device (`Source::Optical` or `Source::Em`); others are ignored.
  void push(const Sample& sample);
  /// Ends the stream (a dwell in progress counts).
  void finish();

  [[nodiscard]] const std::vector<DwellRecord>& records() const { return records_; }
  [[nodiscard]] CollectProgress progress() const;
  /// The coverage as two small maps, from above (x-y) and from the side (x-z) of the optical
  /// frame, over the space the tools have been seen in: '#' a cell with a dwell, '.' one the
  /// tools passed through, ' ' none. Lines end with '\n'.
  [[nodiscard]] std::string coverage_map() const;
  [[nodiscard]] const std::vector<ToolDefinition>& tools() const { return tools_; }

 private:
  struct Timed {
    double t_s;
    Pose pose;
  };
  struct ToolState {
    DwellDetector detector;
    std::vector<Timed> optical;       ///< Ok poses of the tool
    std::vector<Eigen::Quaterniond> dwell_rotations;
    std::size_t dwells = 0;
  };
  Collector() = default;
  void close_dwell(std::size_t tool, const Dwell& dwell);
  [[nodiscard]] std::tuple<int, int, int> cell_of(const Eigen::Vector3d& p) const;

  std::vector<ToolDefinition> tools_;
  CollectOptions options_;
  std::vector<ToolState> state_;
  std::map<std::uint32_t, std::size_t> tool_of_optical_;  ///< optical channel -> tool
  std::map<std::uint32_t, std::vector<Timed>> em_;        ///< EM channel -> its Ok poses
  std::vector<DwellRecord> records_;
  std::size_t dwell_count_ = 0;
  std::map<std::tuple<int, int, int>, int> cells_;  ///< cell -> 1 passed, 2 dwell
};

}  // namespace hybridtrack::session
