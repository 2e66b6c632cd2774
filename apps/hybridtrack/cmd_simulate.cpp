// `hybridtrack simulate`: runs a simulated operating room and writes every device's output
// with ground truth (docs/simulator.md).
#include <chrono>
#include <cstdint>
#include <optional>
#include <string>

#include <fmt/core.h>
#include <fmt/ranges.h>

#include "commands.hpp"
#include "hybridtrack/sim/scenarios.hpp"
#include "hybridtrack/sim/simulation_files.hpp"
#include "json_output.hpp"

namespace hybridtrack::app {
namespace {

struct SimulateArgs {
  std::string scenario;
  std::string out_dir;
  std::optional<std::uint64_t> seed;
  double duration_s = 0.0;
  std::size_t dwell_readings = 0;
  bool quiet = false;
};

int run_simulate(const SimulateArgs& args) {
  auto scene = sim::load_scenario(args.scenario);
  if (!scene) {
    fmt::print(stderr, "error: {}\n", scene.error().message);
    return kExitInputError;
  }
  if (args.seed) scene->seed = *args.seed;
  const std::string name = scene->name;
  const std::uint64_t seed = scene->seed;
  auto world = sim::SimulatedWorld::create(std::move(*scene));
  if (!world) {
    fmt::print(stderr, "error: {}: {}\n", args.scenario, world.error().message);
    return kExitInputError;
  }
  sim::SimulationFileOptions options;
  options.out_dir = args.out_dir;
  options.duration_s = args.duration_s;
  options.dwell_readings = args.dwell_readings;
  const auto start = std::chrono::steady_clock::now();
  if (!args.quiet) {
    options.progress = [start](double t, double total) {
      const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
      if (wall < 1.0) return;
      const int percent = static_cast<int>(100.0 * t / total);
      fmt::print(stderr, "\rsimulate: [{:<40}] {:3d}% ({:.0f} of {:.0f} s simulated)", std::string(percent * 40 / 100, '#'),
                 percent, t, total);
    };
  }
  auto summary = sim::write_simulation(*world, options);
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (!args.quiet && wall >= 1.0) fmt::print(stderr, "\n");
  if (!summary) {
    fmt::print(stderr, "error: {}\n", summary.error().message);
    return kExitInputError;
  }
  fmt::print("scenario {} (seed {}): {:.1f} s simulated in {:.2f} s\n", name, seed, summary->duration_s, wall);
  fmt::print("  EM:      {} cycles at {:.1f} Hz, {} sensor rows\n", summary->em_cycles, summary->em_rate_hz,
             summary->em_rows);
  fmt::print("  optical: {} frames at {:.1f} Hz, {} tool rows\n", summary->optical_frames, summary->optical_rate_hz,
             summary->optical_rows);
  for (std::size_t k = 0; k < summary->optical_tool_names.size(); ++k) {
    fmt::print("  {:<10} not seen in {:.1f} % of optical frames\n", summary->optical_tool_names[k],
               100.0 * summary->optical_missing_share[k]);
  }
  if (summary->pairs > 0) {
    fmt::print("  pairs:   {} calibration pairs in pairs.csv, {} pose pairs in handeye.csv\n", summary->pairs,
               summary->handeye_rows);
  }
  if (summary->freehand_rows > 0) fmt::print("  freehand: {} slow-motion pairs in freehand.csv\n", summary->freehand_rows);
  fmt::print("  output:  {}\n", args.out_dir);

  nlohmann::json j;
  j["scenario"] = name;
  j["seed"] = seed;
  j["duration_s"] = summary->duration_s;
  j["wall_time_s"] = wall;
  j["em"] = {{"cycles", summary->em_cycles}, {"rate_hz", summary->em_rate_hz}, {"rows", summary->em_rows}};
  j["optical"] = {{"frames", summary->optical_frames}, {"rate_hz", summary->optical_rate_hz}, {"rows", summary->optical_rows}};
  nlohmann::json missing = nlohmann::json::object();
  for (std::size_t k = 0; k < summary->optical_tool_names.size(); ++k) {
    missing[summary->optical_tool_names[k]] = summary->optical_missing_share[k];
  }
  j["optical_missing_share"] = missing;
  j["pairs"] = summary->pairs;
  j["dwells_skipped"] = summary->dwells_skipped;
  j["handeye_rows"] = summary->handeye_rows;
  j["freehand_rows"] = summary->freehand_rows;
  j["version"] = HYBRIDTRACK_VERSION;
  if (auto w = write_json_file(std::filesystem::path(args.out_dir) / "summary.json", j); !w) {
    fmt::print(stderr, "error: {}\n", w.error().message);
    return kExitInputError;
  }
  return kExitOk;
}

}  // namespace

void add_simulate_command(CLI::App& app, int& exit_code) {
  auto args = std::make_shared<SimulateArgs>();
  CLI::App* cmd = app.add_subcommand("simulate", "Run a simulated operating room and write device streams and truth");
  cmd->add_option("--scenario", args->scenario,
                  "Built-in scenario (" + fmt::format("{}", fmt::join(sim::builtin_scenario_names(), ", ")) +
                      ") or a scene file (docs/scene-format.md)")
      ->required();
  cmd->add_option("--out", args->out_dir, "Output folder (created if missing)")->required();
  cmd->add_option("--seed", args->seed, "Override the scene's seed");
  cmd->add_option("--dwell-readings", args->dwell_readings,
                  "Calibration pairs average at most this many readings per dwell (0: all; 1: single readings)");
  cmd->add_option("--duration", args->duration_s, "Seconds to simulate (default: the scene's duration)")
      ->check(positive_number());
  cmd->add_flag("--quiet", args->quiet, "No progress bar");
  cmd->callback([args, &exit_code] { exit_code = run_simulate(*args); });
}

}  // namespace hybridtrack::app
