#pragma once
/// Runs a simulated world for a duration and writes every device's output stream with
/// timestamps and status, the ground truth beside it, and the calibration pairs of every
/// dwell, as documented CSV files (docs/simulator.md):
///   em.csv       one row per EM sensor per cycle: device output, true pose (EM frame) and
///                the measured coupling matrix
///   optical.csv  one row per optical tool per frame: device output and true pose (opt frame)
///   frames.csv   the true T_opt_em at 10 Hz (it changes when the table tilts)
///   pairs.csv    per dwell and EM sensor on a tool with LEDs: the averaged EM reading and
///                the optical reference of the same point (the issue-4 pairs format)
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
  /// Called now and then with the simulated time reached and the total (s); may be empty.
  std::function<void(double t_s, double total_s)> progress;
};

/// What a run produced.
struct SimulationSummary {
  double duration_s = 0.0;
  std::size_t em_cycles = 0;
  std::size_t optical_frames = 0;
  std::size_t em_rows = 0;
  std::size_t optical_rows = 0;
  std::size_t pairs = 0;          ///< rows of pairs.csv
  std::size_t dwells_skipped = 0; ///< dwells without an Ok EM or optical sample
  std::vector<std::string> optical_tool_names;
  std::vector<double> optical_missing_share;  ///< per optical tool: frames not Ok / frames
  double em_rate_hz = 0.0;
  double optical_rate_hz = 0.0;
};

/// Runs `world` from t = 0 and writes the files. Fails with an `Io` error naming the file
/// when a file cannot be written.
[[nodiscard]] Result<SimulationSummary> write_simulation(SimulatedWorld& world, const SimulationFileOptions& options);

}  // namespace hybridtrack::sim
