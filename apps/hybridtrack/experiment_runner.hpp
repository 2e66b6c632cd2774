#pragma once
// Runs the steps of `hybridtrack experiment`: jobs made of commands of this program (each a
// child process with its output in a log file) and a finishing function, on a few worker
// threads, a job starting when the jobs it waits for are done, with a progress bar.
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "hybridtrack/core/error.hpp"

namespace hybridtrack::app {

/// One run of this program: `hybridtrack ARGS...`, stdout and stderr into `log`.
struct ExperimentStep {
  std::string label;              ///< for the progress line and errors ("calibrate poly")
  std::vector<std::string> args;  ///< the subcommand and its options
  std::filesystem::path log;
};

struct ExperimentJob {
  std::string name;
  std::vector<std::string> after;        ///< names of jobs that must be done first
  std::vector<ExperimentStep> steps;     ///< run in order
  std::function<Result<void>()> finish;  ///< runs after the steps (may be empty)
};

/// Runs every job on `workers` threads (>= 1). Stops starting jobs after the first failure
/// and returns it: "job table1: step 'calibrate poly' exited with 1 (log: FILE): LAST LINE".
/// `progress`: draw a bar on stderr. Fails with InvalidArgument on an unknown `after` name or
/// a cycle.
[[nodiscard]] Result<void> run_experiment_jobs(std::vector<ExperimentJob>& jobs, unsigned workers, bool progress);

}  // namespace hybridtrack::app
