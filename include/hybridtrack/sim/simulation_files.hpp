#pragma once
/// Runs a simulated world for a duration and writes every device's output stream with
/// timestamps and status, the ground truth beside it, and the calibration pairs of every
/// dwell and of slow free-hand motion, as documented CSV files (docs/simulator.md):
///   em.csv       one row per EM sensor per cycle: device output, true pose (EM frame) and
///                the measured coupling matrix
///   optical.csv  one row per optical tool per frame: device output and true pose (opt frame)
///   frames.csv   the true T_opt_em at 10 Hz (it changes when the table tilts)
///   pairs.csv    per dwell and EM sensor on a tool with LEDs: the averaged EM reading and
///                the optical reference of the same point (the issue-4 pairs format)
///   handeye.csv  per dwell and EM sensor on a tool with LEDs: the averaged EM reading and
///                the averaged optical MARKER pose T_opt_tool (input of `hybridtrack handeye`)
///   freehand.csv slow free-hand motion of tools with LEDs and EM sensors (and
///                `ToolSpec::freehand_pairs`): each accepted Ok
///                EM sample with the optical reference of the same point at the same instant
///                (tool pose interpolated between the bracketing optical frames)
///   events.csv   the scene's scripted events
///   summary.json counts, rates, the share of frames each optical tool was missing

#include <cstddef>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/sim/world.hpp"

namespace hybridtrack::sim {

/// Options of `write_simulation`.
struct SimulationFileOptions {
  std::filesystem::path out_dir;  ///< created if missing
  double duration_s = 0.0;        ///< <= 0: the scene's duration
  /// pairs.csv / handeye.csv: average at most this many Ok readings per dwell and device
  /// (the first ones inside the dwell window); 0: all of them. 1 gives single-reading pairs.
  std::size_t dwell_readings = 0;
  /// Called now and then with the simulated time reached and the total (s); may be empty.
  std::function<void(double t_s, double total_s)> progress;

  /// freehand.csv: a pair is kept only while the sensor point moves slower than this
  /// (mm/s, > 0), measured from the optical tool poses (see `freehand_speed_span_s`).
  double freehand_max_speed_mm_s = 20.0;
  /// freehand.csv: ... and the tool turns slower than this (deg/s, > 0).
  double freehand_max_angular_speed_deg_s = 10.0;
  /// freehand.csv: at most one row per sensor in this time (s, >= 0).
  double freehand_min_interval_s = 0.02;
  /// freehand.csv: time span of the two Ok optical frames the speeds are measured between
  /// (s, >= 0): the frames m periods before and after the bracketing pair, with the
  /// smallest m >= 0 that makes the span (2 m + 1) optical periods at least this long.
  /// 0 measures between the bracketing frames themselves; at the default 0.2 s the
  /// optical noise adds about 3 mm/s and 2 deg/s (median) instead of 31 mm/s and 22 deg/s.
  double freehand_speed_span_s = 0.2;
};

/// What a run produced.
struct SimulationSummary {
  double duration_s = 0.0;
  std::size_t em_cycles = 0;
  std::size_t optical_frames = 0;
  std::size_t em_rows = 0;
  std::size_t optical_rows = 0;
  std::size_t pairs = 0;           ///< rows of pairs.csv
  std::size_t handeye_rows = 0;    ///< rows of handeye.csv (one per row of pairs.csv)
  std::size_t freehand_rows = 0;   ///< rows of freehand.csv
  std::size_t dwells_skipped = 0;  ///< dwells without an Ok EM or optical sample
  std::vector<std::string> optical_tool_names;
  std::vector<double> optical_missing_share;  ///< per optical tool: frames not Ok / frames
  double em_rate_hz = 0.0;
  double optical_rate_hz = 0.0;
};

/// Runs `world` from t = 0 and writes the files. Fails with `InvalidArgument` naming the
/// option when a freehand option is out of its domain, and with an `Io` error naming the
/// file when a file cannot be written.
[[nodiscard]] Result<SimulationSummary> write_simulation(SimulatedWorld& world, const SimulationFileOptions& options);

}  // namespace hybridtrack::sim
