#pragma once
// The output files of one simulated `paper-lab` run, shared by the whole-scenario tests.
// Under CTest the `paper_lab_simulation` fixture writes them once with `hybridtrack
// simulate` and passes the folder in HYBRIDTRACK_PAPER_LAB_DIR; a test binary run by hand
// writes them itself, once per process.
#include <Eigen/Core>
#include <cstdlib>
#include <filesystem>
#include <random>
#include <string>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/io/csv_table.hpp"
#include "hybridtrack/sim/scenarios.hpp"
#include "hybridtrack/sim/simulation_files.hpp"

namespace hybridtrack::sim::testing {

/// Columns `<prefix>x`, `<prefix>y` and `<prefix>z` of row `row` of one of the run's tables
/// (which must have them, with numbers).
inline Eigen::Vector3d csv_point(const io::CsvTable& t, std::size_t row, const std::string& prefix) {
  return {*t.number(row, *t.column(prefix + "x")), *t.number(row, *t.column(prefix + "y")),
          *t.number(row, *t.column(prefix + "z"))};
}

inline Result<std::filesystem::path> paper_lab_output() {
  static const Result<std::filesystem::path> dir = []() -> Result<std::filesystem::path> {
    if (const char* env = std::getenv("HYBRIDTRACK_PAPER_LAB_DIR"); env != nullptr && *env != '\0') {
      const std::filesystem::path d(env);
      if (!std::filesystem::exists(d / "summary.json")) {
        return fail(ErrorCode::NotFound, "HYBRIDTRACK_PAPER_LAB_DIR=" + d.string() +
                                             " has no summary.json (did the paper_lab_simulation fixture fail?)");
      }
      return d;
    }
    auto scene = load_scenario("paper-lab");
    if (!scene) return std::unexpected(scene.error());
    auto world = SimulatedWorld::create(std::move(*scene));
    if (!world) return std::unexpected(world.error());
    std::random_device rd;
    SimulationFileOptions options;
    options.out_dir = std::filesystem::temp_directory_path() / ("hybridtrack-paper-lab-" + std::to_string(rd()));
    auto summary = write_simulation(*world, options);
    if (!summary) return std::unexpected(summary.error());
    return options.out_dir;
  }();
  return dir;
}

}  // namespace hybridtrack::sim::testing
