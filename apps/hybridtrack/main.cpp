// hybridtrack: hybrid magneto-optic tracking for surgical navigation.
#include <CLI/CLI.hpp>
#include <fmt/core.h>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include "commands.hpp"

int main(int argc, char** argv) {
  // Log lines (the server's client events and faults) go to stderr: stdout holds the view
  // and the results.
  spdlog::set_default_logger(spdlog::stderr_color_mt("hybridtrack"));
  CLI::App app{"hybridtrack: hybrid magneto-optic tracking for surgical navigation", "hybridtrack"};
  app.set_version_flag("--version", std::string("hybridtrack ") + HYBRIDTRACK_VERSION);
  app.require_subcommand(1);
  int exit_code = hybridtrack::app::kExitOk;
  hybridtrack::app::add_run_command(app, exit_code);
  hybridtrack::app::add_collect_command(app, exit_code);
  hybridtrack::app::add_align_clocks_command(app, exit_code);
  hybridtrack::app::add_calibrate_session_command(app, exit_code);
  hybridtrack::app::add_register_command(app, exit_code);
  hybridtrack::app::add_pivot_command(app, exit_code);
  hybridtrack::app::add_simulate_command(app, exit_code);
  hybridtrack::app::add_calibrate_command(app, exit_code);
  hybridtrack::app::add_correct_command(app, exit_code);
  hybridtrack::app::add_evaluate_command(app, exit_code);
  hybridtrack::app::add_handeye_command(app, exit_code);
  hybridtrack::app::add_detect_command(app, exit_code);
  hybridtrack::app::add_replay_command(app, exit_code);
  hybridtrack::app::add_bench_command(app, exit_code);
  hybridtrack::app::add_decode_command(app, exit_code);
  hybridtrack::app::add_emulate_command(app, exit_code);
  hybridtrack::app::add_experiment_command(app, exit_code);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);  // prints help, version or the usage error
    return code == 0 ? 0 : hybridtrack::app::kExitUsage;
  }
  return exit_code;
}
