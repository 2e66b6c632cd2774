#pragma once
// The subcommands of the `hybridtrack` program, one file each. Each `add_*` registers its
// options on `app` and, when the subcommand runs, stores the process exit code in `exit_code`.
//
// Exit codes: 0 success; 1 bad input (the message names the value); 2 bad command line;
// 3 the estimate was computed but is not usable (the report says why).

#include <CLI/CLI.hpp>

namespace hybridtrack::app {

inline constexpr int kExitOk = 0;
inline constexpr int kExitInputError = 1;
inline constexpr int kExitUsage = 2;
inline constexpr int kExitNotUsable = 3;

/// Command-line validators with short messages that name the value.
CLI::Validator positive_number();
CLI::Validator non_negative_number();

void add_register_command(CLI::App& app, int& exit_code);
void add_pivot_command(CLI::App& app, int& exit_code);
void add_run_command(CLI::App& app, int& exit_code);
void add_collect_command(CLI::App& app, int& exit_code);
void add_align_clocks_command(CLI::App& app, int& exit_code);
void add_calibrate_session_command(CLI::App& app, int& exit_code);
void add_simulate_command(CLI::App& app, int& exit_code);
void add_calibrate_command(CLI::App& app, int& exit_code);
void add_correct_command(CLI::App& app, int& exit_code);
void add_evaluate_command(CLI::App& app, int& exit_code);
void add_handeye_command(CLI::App& app, int& exit_code);
void add_detect_command(CLI::App& app, int& exit_code);
void add_bench_command(CLI::App& app, int& exit_code);
void add_replay_command(CLI::App& app, int& exit_code);
void add_decode_command(CLI::App& app, int& exit_code);
void add_emulate_command(CLI::App& app, int& exit_code);
void add_experiment_command(CLI::App& app, int& exit_code);

}  // namespace hybridtrack::app
