// `hybridtrack align-clocks --config FILE`: two replayed devices whose files share no clock
// (NDI Track exports of an Aurora and a Polaris, started by hand) put on one clock by their
// common motion: per tool with an optical marker and an EM sensor, the marker's path against
// the sensor's, by speed cross-correlation over +-60 s refined on a fine grid
// (`registration::align_clocks`), with its uncertainty from disjoint segments. Prints the
// offset found and, with --out, writes the configuration with devices.em.time_offset_s set,
// for `collect` and `run`. Speed is frame-independent, so neither the registration nor the
// sensor's offset on the tool is needed first (the marker origin stands in for the sensor).
#include <fmt/core.h>
#include <toml++/toml.h>

#include <algorithm>
#include <optional>
#include <string>
#include <vector>

#include "commands.hpp"
#include "hybridtrack/registration/clock_alignment.hpp"
#include "hybridtrack/session/device_session.hpp"
#include "hybridtrack/session/replay_samples.hpp"
#include "derived_config.hpp"
#include "run_setup.hpp"

namespace hybridtrack::app {
namespace {

struct AlignArgs {
  std::string config;
  std::string out;
  double max_offset_s = 60.0;
};

int run_align_clocks(const AlignArgs& a) {
  auto loaded = load_run_config(a.config);
  if (!loaded) return loaded.error();
  const session::RunConfig& config = *loaded;
  if (config.optical.driver != "replay" || config.em.driver != "replay" || config.optical.file_format == "recording" ||
      config.em.file_format == "recording") {
    fmt::print(stderr, "error: devices: align-clocks needs both devices replayed from device files (driver \"replay\", "
                       "file_format \"device-csv\" or \"ndi-track\")\n");
    return kExitInputError;
  }
  auto tools = session::read_tool_files(config.tools.files);
  if (!tools) {
    fmt::print(stderr, "error: {}\n", tools.error().message);
    return kExitInputError;
  }
  session::DeviceConfig em_device = config.em;
  em_device.time_offset_s = 0.0;  // measured from scratch
  auto optical = session::read_replay_samples(config.optical, 0, Source::Optical);
  auto em = session::read_replay_samples(em_device, 1, Source::Em);
  if (!optical || !em) {
    fmt::print(stderr, "error: {}\n", !optical ? optical.error().message : em.error().message);
    return kExitInputError;
  }
  registration::ClockAlignmentOptions options;
  options.max_offset_s = a.max_offset_s;
  std::optional<registration::ClockAlignmentReport> best;
  std::string best_tool;
  for (const ToolDefinition& tool : *tools) {
    if (!tool.has_optical() || !tool.has_em()) continue;
    std::vector<double> t_opt, t_em;
    std::vector<Eigen::Vector3d> p_opt, p_em;
    for (const Sample& s : *optical) {
      if (s.sensor_id != tool.optical->channel || s.status != TrackingStatus::Ok) continue;
      if (!t_opt.empty() && s.time.host_s <= t_opt.back()) continue;
      t_opt.push_back(s.time.host_s);
      p_opt.push_back(s.pose.translation());
    }
    for (const Sample& s : *em) {
      if (s.sensor_id != tool.sensors[0].channel || s.status != TrackingStatus::Ok) continue;
      if (!t_em.empty() && s.time.host_s <= t_em.back()) continue;
      t_em.push_back(s.time.host_s);
      p_em.push_back(s.pose.translation());
    }
    auto r = registration::align_clocks(t_opt, p_opt, t_em, p_em, options);
    if (!r) {
      fmt::print("  {}: {}\n", tool.name, r.error().message);
      continue;
    }
    fmt::print("  {} (marker against sensor '{}'): offset {:.4f} s, uncertainty {:.4f} s over {} segments, correlation "
               "{:.3f} (second peak {:.3f} at {:.2f} s){}\n",
               tool.name, tool.sensors[0].name, r->offset_s, r->uncertainty_s, r->segments_used, r->correlation,
               r->second_peak_correlation, r->second_peak_offset_s,
               r->usable() ? "" : fmt::format(": NOT USABLE ({})", r->degeneracy()));
    if (r->usable() && (!best || r->uncertainty_s < best->uncertainty_s)) {
      best = *r;
      best_tool = tool.name;
    }
  }
  if (!best) {
    fmt::print(stderr, "error: no tool gives a usable clock alignment (above): record a stretch of brisk motion of a "
                       "tool both devices track\n");
    return kExitNotUsable;
  }
  // The EM files' times minus the offset are on the optical file's clock.
  const double time_offset_s = -best->offset_s;
  fmt::print("clock offset: the EM file runs {:.4f} s (sd {:.4f} s) after the optical file (from {}): "
             "devices.em.time_offset_s = {:.6f}\n",
             best->offset_s, best->uncertainty_s, best_tool, time_offset_s);
  if (!a.out.empty()) {
    const auto set_offset = [time_offset_s](toml::table& root) {
      root["devices"]["em"].as_table()->insert_or_assign("time_offset_s", time_offset_s);
    };
    if (auto w = write_derived_config(a.config, a.out,
                                      fmt::format("Written by hybridtrack align-clocks from {}: devices.em.time_offset_s "
                                                  "measured (sd {:.4f} s).",
                                                  a.config, best->uncertainty_s),
                                      set_offset);
        !w) {
      fmt::print(stderr, "error: {}\n", w.error().message);
      return kExitInputError;
    }
    fmt::print("configuration: {}\n", a.out);
  }
  return kExitOk;
}

}  // namespace

void add_align_clocks_command(CLI::App& app, int& exit_code) {
  auto args = std::make_shared<AlignArgs>();
  CLI::App* cmd = app.add_subcommand(
      "align-clocks", "Put two replayed devices' files that share no clock on one clock by their common motion");
  cmd->add_option("--config", args->config, "Configuration with both devices replayed and tools.files")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--out", args->out, "Write the configuration with devices.em.time_offset_s set");
  cmd->add_option("--max-offset", args->max_offset_s, "Offsets searched (s, both ways)")->check(positive_number());
  cmd->callback([args, &exit_code] { exit_code = run_align_clocks(*args); });
}

}  // namespace hybridtrack::app
