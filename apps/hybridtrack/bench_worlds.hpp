#pragma once
// `bench guarantee --worlds A-B` (the guarantee over generated rooms, optionally one shard of
// them) and `bench guarantee-merge` (shard reports into one): experiments/world_guarantee.hpp
// does the work; this is the command line's side of it (calibration, progress, files).

#include <cstddef>
#include <string>
#include <vector>

#include "startup_calibration.hpp"

namespace hybridtrack::app {

/// Options of `bench guarantee --worlds`.
struct WorldsArgs {
  std::string worlds;  ///< "A-B", as given
  std::string shard;   ///< "i/N", empty: every world of the range
  double duration_s = 0.0;
  double bound_margin_mm = 0.0;
  std::size_t max_violations = 50;
  std::size_t jobs = 0;                   ///< 0: one per core
  StartupCalibrationRequest calibration;  ///< its scenario is set per world
  std::string out;
  bool quiet = false;
};

/// Runs the worlds and prints (and writes) the report; returns the process exit code.
[[nodiscard]] int run_worlds_guarantee(const WorldsArgs& args);

/// Options of `bench guarantee-merge`.
struct MergeArgs {
  std::vector<std::string> files;
  std::string out;
};

/// Merges shard reports, prints the merged report (and writes it); returns the exit code.
[[nodiscard]] int run_guarantee_merge(const MergeArgs& args);

}  // namespace hybridtrack::app
