#pragma once
// `hybridtrack experiment`: the paper's tables and figures and ours beside them, each
// experiment a job of this program's own commands (simulate, calibrate, evaluate, detect,
// bench guarantee, run) whose outputs are turned into NAME.json, NAME.md and plots.
// docs/results.md has the report; docs/file-formats.md the JSON keys.
#include <cstdint>
#include <filesystem>
#include <map>
#include <mutex>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "experiment_runner.hpp"
#include "hybridtrack/core/error.hpp"

namespace hybridtrack::app {

/// What every experiment is given.
struct ExperimentContext {
  std::filesystem::path out_dir;   ///< NAME.json, NAME.md, plots, REPORT.md
  std::filesystem::path work_dir;  ///< the commands' own outputs and logs (out_dir/work)
  std::uint64_t seed = 1;          ///< noise seed of the first simulated run; others count up from it
  bool quick = false;              ///< reduced sizes (tests): shorter guarantee and strip runs

  /// Each experiment's Markdown section, by name (filled by the jobs' finish functions).
  std::map<std::string, std::string>* sections = nullptr;
  std::mutex* sections_mutex = nullptr;
  void add_section(const std::string& name, std::string markdown) const;
  /// `hybridtrack ARGS` with its log in the work folder.
  [[nodiscard]] ExperimentStep step(std::string label, std::vector<std::string> args) const;
};

/// The jobs of table1 and table3 (one paper-lab simulation shared) and the field plot.
void add_accuracy_jobs(const ExperimentContext& c, bool table1, bool table3, std::vector<ExperimentJob>& jobs);
/// The jobs of table2, fig5 and fig6 (the detection experiment in paper-lab, and the
/// combined detector at each fixed threshold) and the ROC plot.
void add_detection_jobs(const ExperimentContext& c, bool table2, bool fig5, bool fig6,
                        std::vector<ExperimentJob>& jobs);
/// The job of guarantee (both fusion modes) and the or-case error-over-time strip.
void add_guarantee_jobs(const ExperimentContext& c, std::vector<ExperimentJob>& jobs);

/// Writes DIR/NAME.gp (`script` after a terminal and output line) and runs gnuplot twice,
/// for DIR/NAME.png and DIR/NAME.svg. Fails naming the script when gnuplot fails.
[[nodiscard]] Result<void> gnuplot(const std::filesystem::path& dir, const std::string& name, const std::string& script,
                                   int width = 900, int height = 560);

/// A JSON file one of the experiment's commands wrote; `Parse` naming it when it is not JSON.
[[nodiscard]] Result<nlohmann::json> read_json_file(const std::filesystem::path& path);

/// "1.23 ± 0.45" (mm or deg, two decimals); "-" for a missing value.
[[nodiscard]] std::string mean_sd(double mean, double sd);

}  // namespace hybridtrack::app
