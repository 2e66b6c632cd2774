#include "run_setup.hpp"

#include <fmt/core.h>

#include <algorithm>
#include <cstdio>
#include <limits>
#include <utility>

#include "commands.hpp"
#include "hybridtrack/fusion/engine_defaults.hpp"
#include "hybridtrack/igtl/wire.hpp"
#include "hybridtrack/session/device_session.hpp"
#include "hybridtrack/sim/scenarios.hpp"

namespace hybridtrack::app {
namespace {

/// Applies the configuration's [fusion] tunables over the defaults.
Result<void> apply_fusion_config(const session::FusionConfig& f, fusion::EngineOptions& o) {
  if (f.error_limit_mm) o.fusion.limits.error_limit_mm = *f.error_limit_mm;
  if (f.max_optical_age_s) o.fusion.limits.max_optical_age_s = *f.max_optical_age_s;
  if (f.max_em_age_s) o.fusion.limits.max_em_age_s = *f.max_em_age_s;
  if (f.missing_after_s) o.fusion.limits.missing_after_s = *f.missing_after_s;
  if (f.handover_s) o.fusion.handover_s = *f.handover_s;
  if (f.bias_time_constant_s) o.fusion.bias.time_constant_s = *f.bias_time_constant_s;
  return fusion::validate(o.fusion);
}

/// The simulated devices' latencies (the scene's unless configured) and the reference tool.
Result<void> apply_config(const session::RunConfig& c, const std::vector<ToolDefinition>& tools,
                          fusion::EngineOptions& o) {
  if (c.optical.latency_s) o.optical_latency_s = *c.optical.latency_s;
  if (c.em.latency_s) o.em_latency_s = *c.em.latency_s;
  auto reference = session::reference_tool_index(c.fusion, tools);
  if (!reference) return std::unexpected(reference.error());
  o.reference_tool = *reference;
  return apply_fusion_config(c.fusion, o);
}

/// A run on the user's devices: everything from the tool and calibration files.
std::expected<RunSetup, int> prepare_device_run(session::RunConfig config, RunSetup s, bool quiet) {
  if (config.optical.driver == "sim" || config.em.driver == "sim") {
    fmt::print(stderr,
               "error: devices.{}.driver \"sim\": a simulated device cannot be mixed with real or replayed ones "
               "(emulate it instead: `hybridtrack emulate`)\n",
               config.optical.driver == "sim" ? "optical" : "em");
    return std::unexpected(kExitInputError);
  }
  auto ds = session::prepare_device_session(config, s.mode);
  if (!ds) {
    fmt::print(stderr, "error: {}\n", ds.error().message);
    return std::unexpected(kExitInputError);
  }
  s.simulated = false;
  s.tool_definitions = ds->tools;
  s.session.tools = ds->tools;
  s.calibration.calibration = std::move(ds->calibration);
  s.calibration.origin = fmt::format("file {}", config.calibration.file);
  s.options = ds->options;
  s.figures = std::move(ds->figures);
  s.optical_error_mm = ds->optical_error_mm;
  if (!quiet) {
    for (const std::string& line : s.figures) fmt::print("device figures: {}\n", line);
  }
  if (auto v = apply_fusion_config(config.fusion, s.options); !v) {
    fmt::print(stderr, "error: {}\n", v.error().message);
    return std::unexpected(kExitInputError);
  }
  if (s.options.reference_tool) s.reference_name = s.session.tools[*s.options.reference_tool].name;
  s.duration_s = config.duration_s ? *config.duration_s : std::numeric_limits<double>::infinity();
  s.config = std::move(config);
  return s;
}

}  // namespace

std::expected<session::RunConfig, int> load_run_config(const std::string& config_path) {
  if (config_path.empty()) return session::RunConfig{};
  auto read = session::read_run_config(config_path);
  if (!read) {
    fmt::print(stderr, "error: --config: {}\n", read.error().message);
    return std::unexpected(kExitInputError);
  }
  return std::move(*read);
}

std::expected<RunSetup, int> prepare_run(session::RunConfig config, bool quiet) {
  RunSetup s;
  auto mode = fusion::parse_fusion_mode(config.fusion.mode);
  if (!mode) {
    fmt::print(stderr, "error: fusion.mode: {}\n", mode.error().message);
    return std::unexpected(kExitInputError);
  }
  s.mode = *mode;
  if (config.optical.driver != "sim" || config.em.driver != "sim") return prepare_device_run(std::move(config), std::move(s), quiet);
  auto scene = sim::load_scenario(config.simulation.scenario);
  if (!scene) {
    fmt::print(stderr, "error: simulation.scenario: {}\n", scene.error().message);
    return std::unexpected(kExitInputError);
  }
  s.scene = std::move(*scene);

  StartupCalibrationRequest request;
  request.scenario = config.simulation.scenario;
  request.file = config.calibration.file;
  request.method = config.calibration.method;
  request.cache_dir = config.calibration.cache_dir;
  if (!quiet) {
    fmt::print("calibration: {} ...\n", request.file.empty() ? "start-up calibration of the scenario" : request.file);
    std::fflush(stdout);
  }
  auto calibration = startup_calibration(s.scene, request);
  if (!calibration) {
    fmt::print(stderr, "error: {}\n", calibration.error().message);
    return std::unexpected(kExitInputError);
  }
  if (!calibration->warning.empty()) fmt::print(stderr, "warning: {}\n", calibration->warning);
  s.calibration = std::move(*calibration);
  const field::Calibration& cal = s.calibration.calibration;
  if (!quiet) {
    fmt::print("calibration: {}: {} model, registration FRE {:.2f} mm, field CV RMS {:.2f} mm, p95 {:.2f} mm\n",
               s.calibration.origin, cal.method(), cal.registration.fre_rms_mm, cal.fit.cv_rms_mm, cal.fit.cv_p95_mm);
    for (const std::string& note : s.calibration.notes) fmt::print("calibration: {}\n", note);
  }

  sim::Scene run_scene = s.scene;
  run_scene.seed = config.simulation.seed ? *config.simulation.seed : s.scene.seed + 1;
  s.seed = run_scene.seed;
  s.duration_s = config.duration_s ? std::min(*config.duration_s, run_scene.duration_s) : run_scene.duration_s;
  auto world = sim::SimulatedWorld::create(run_scene);
  if (!world) {
    fmt::print(stderr, "error: {}\n", world.error().message);
    return std::unexpected(kExitInputError);
  }
  s.world = std::make_unique<sim::SimulatedWorld>(std::move(*world));
  auto session = simdevices::make_sim_session(*s.world, config.tools.track);
  if (!session) {
    fmt::print(stderr, "error: tools.track: {}\n", session.error().message);
    return std::unexpected(kExitInputError);
  }
  s.session = std::move(*session);
  s.options = simdevices::default_engine_options(*s.world, cal, s.mode);
  if (config.fusion.calibrate_latency && !config.em.latency_s) {
    auto latency_world = sim::SimulatedWorld::create(s.scene);
    if (!latency_world) {
      fmt::print(stderr, "error: {}\n", latency_world.error().message);
      return std::unexpected(kExitInputError);
    }
    const double optical_latency = config.optical.latency_s ? *config.optical.latency_s : s.options.optical_latency_s;
    // The first 60 s of the calibration world (or-case: its free-hand sweep).
    auto latency = simdevices::estimate_em_latency(*latency_world, optical_latency, 2.0, 62.0);
    if (!latency) {
      fmt::print(stderr, "error: fusion.calibrate_latency: {}\n", latency.error().message);
      return std::unexpected(kExitNotUsable);
    }
    if (!quiet) {
      fmt::print("latency: EM {:.1f} ms by temporal calibration (optical {:.1f} ms)\n", 1000.0 * *latency,
                 1000.0 * optical_latency);
    }
    config.em.latency_s = *latency;
  }
  if (auto v = apply_config(config, s.session.tools, s.options); !v) {
    fmt::print(stderr, "error: {}\n", v.error().message);
    return std::unexpected(kExitInputError);
  }
  if (s.options.reference_tool) s.reference_name = s.session.tools[*s.options.reference_tool].name;
  s.config = std::move(config);
  return s;
}

std::vector<std::string> served_device_names(const std::vector<ToolDefinition>& tools,
                                             const std::string& reference_name) {
  std::vector<std::string> names;
  for (const ToolDefinition& tool : tools) {
    // The reference tool itself stays in the tracker's frame.
    const bool is_reference = tool.name == reference_name;
    names.push_back(igtl::transform_device_name(tool.name, is_reference ? "Tracker" : reference_name));
  }
  return names;
}

io::RecordingInfo recording_info(const RunSetup& setup) {
  io::RecordingInfo info;
  info.scenario = setup.simulated ? setup.config.simulation.scenario : "";
  info.seed = setup.seed;
  info.mode = std::string(fusion::to_string(setup.mode));
  info.calibration = setup.calibration.origin;
  info.reference = setup.reference_name;
  info.optical_device = setup.options.optical_device;
  info.em_device = setup.options.em_device;
  for (const ToolDefinition& tool : setup.session.tools) {
    info.tools.push_back(io::recording_tool(tool));
  }
  return info;
}

}  // namespace hybridtrack::app
