// `hybridtrack run`: the main job, the hybrid tracker running live. With no configuration it
// runs the embedded default: the simulated `or-case` operating room, its start-up
// calibration (fitted once and then read from the cache), fused tracking of every tool, and
// a live terminal view. The [devices] sections may name hardware instead (a Flock of Birds,
// an NDI tracker, real or emulated) or a recording.
// Threads: each device is a `devices::Tracker` read by its own `TrackerRunner` thread (paced
// in real time, or `--speed` times faster for simulated and replayed devices), pushing samples
// into the pipeline's bounded queue; with `--speed 0` both simulated devices are one
// deterministic stream instead, as fast as possible. The fusion thread owns the engine; the
// main thread draws the view and watches for Ctrl-C; a writer thread writes `--poses-csv`.
// Exits after `--duration` (or the scenario's or recording's end; with hardware: on Ctrl-C).
#include <fmt/core.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "commands.hpp"
#include "hybridtrack/core/bounded_queue.hpp"
#include "hybridtrack/core/statistics.hpp"
#include "hybridtrack/devices/drivers/tracker_runner.hpp"
#include "hybridtrack/fusion/pipeline.hpp"
#include "hybridtrack/session/device_session.hpp"
#include "hybridtrack/session/pose_csv_writer.hpp"
#include "hybridtrack/session/pose_tally.hpp"
#include "hybridtrack/session/session_outputs.hpp"
#include "hybridtrack/session/run_config.hpp"
#include "hybridtrack/sim/scenarios.hpp"
#include "hybridtrack/simdevices/scene_truth.hpp"
#include "hybridtrack/simdevices/sim_session.hpp"
#include "json_output.hpp"
#include "process_memory.hpp"
#include "run_devices.hpp"
#include "run_setup.hpp"
#include "session_feed.hpp"

namespace hybridtrack::app {
namespace {

struct RunArgs {
  std::string config;
  std::optional<double> duration_s;
  std::optional<double> speed;
  std::optional<std::string> mode;
  std::optional<std::string> view;
  std::optional<std::uint64_t> seed;
  std::optional<std::string> calibration;
  std::optional<std::string> poses_csv;
  std::optional<std::string> summary_json;
  std::optional<std::string> record;
  std::optional<std::uint16_t> igtl_port;
  bool no_server = false;
  std::optional<double> scene_epoch_s;
};

std::string status_text(TrackingStatus s) {
  return std::string(hybridtrack::to_string(s));
}

std::string warnings_text(std::uint32_t flags) {
  std::string w;
  const auto add = [&](std::uint32_t bit, const char* text) {
    if (flags & bit) w += (w.empty() ? "" : ", ") + std::string(text);
  };
  add(fusion::kFlagOccluded, "occluded");
  add(fusion::kFlagEmDistorted, "EM distorted");
  add(fusion::kFlagEmOutOfVolume, "EM outside calibrated volume");
  add(fusion::kFlagRegistrationDrift, "registration drift");
  add(fusion::kFlagHandOver, "hand-over");
  add(fusion::kFlagFieldChanged, "field changed elsewhere");
  add(fusion::kFlagCalibrationError, "calibration error high here");
  return w;
}

int run_live(const RunArgs& a) {
  // 1. Configuration: the file (or the defaults), then the command line over it.
  auto loaded = load_run_config(a.config);
  if (!loaded) return loaded.error();
  session::RunConfig config = std::move(*loaded);
  if (a.duration_s) config.duration_s = *a.duration_s;
  if (a.speed) config.simulation.speed = *a.speed;
  if (a.mode) config.fusion.mode = *a.mode;
  if (a.view) config.output.view = *a.view;
  if (a.seed) config.simulation.seed = *a.seed;
  if (a.calibration) config.calibration.file = *a.calibration;
  if (a.poses_csv) config.output.poses_csv = *a.poses_csv;
  if (a.summary_json) config.output.summary_json = *a.summary_json;
  if (a.record) config.output.record = *a.record;
  if (a.igtl_port) config.server.port = *a.igtl_port;
  if (a.no_server) config.server.enabled = false;
  if ((config.optical.hardware() || config.em.hardware()) && config.simulation.speed != 1.0) {
    fmt::print(stderr, "error: simulation.speed (--speed): must be 1 with hardware devices, got {}\n",
               config.simulation.speed);
    return kExitUsage;
  }
  if (auto mode = fusion::parse_fusion_mode(config.fusion.mode); mode) {
    const bool simulated = config.optical.driver == "sim" && config.em.driver == "sim";
    if (simulated) {
      fmt::print("hybridtrack run: {} (simulated), {} fusion\n", config.simulation.scenario, fusion::to_string(*mode));
    } else {
      fmt::print("hybridtrack run: optical {}, EM {}, {} fusion\n", config.optical.driver, config.em.driver,
                 fusion::to_string(*mode));
    }
  }

  // 2. The world, its calibration and the engine.
  auto prepared = prepare_run(config);
  if (!prepared) return prepared.error();
  RunSetup& setup = *prepared;
  config = setup.config;
  double duration = setup.duration_s;
  const fusion::EngineOptions& options = setup.options;
  auto engine = fusion::FusionEngine::create(setup.session.tools, setup.calibration.calibration, options);
  if (!engine) {
    fmt::print(stderr, "error: {}\n", engine.error().message);
    return kExitInputError;
  }

  // The devices: trackers on one session clock (s since the start, times the speed of the
  // simulated and replayed devices), or with --speed 0 the simulated world as one stream.
  const double speed = config.simulation.speed;
  const bool one_stream = config.optical.driver == "sim" && config.em.driver == "sim" && speed == 0.0;
  // The session clock starts once the devices are made (set again below): reading a large
  // replayed file must not eat into its replay, which at --speed 20 would release the first
  // seconds' samples in one burst. No tracker reads the clock before its runner starts.
  auto start = std::chrono::steady_clock::now();
  const std::optional<ProcessMemory> memory_start = process_memory();
  const auto session_clock = [&start, pace = speed > 0.0 ? speed : 1.0] {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count() * pace;
  };
  RunDevices run_devices;
  if (!one_stream) {
    auto made = make_run_devices(setup, session_clock, speed > 0.0 ? speed : 1.0, duration);
    if (!made) return made.error();
    run_devices = std::move(*made);
    if (run_devices.hardware) {
      duration = config.duration_s ? *config.duration_s : std::numeric_limits<double>::infinity();
    } else if (run_devices.replay_end_s > 0.0 && !run_devices.world) {
      duration = config.duration_s ? std::min(*config.duration_s, run_devices.replay_end_s) : run_devices.replay_end_s;
    }
    for (const RunDevice& d : run_devices.devices) fmt::print("device {}\n", d.description);
  }
  start = std::chrono::steady_clock::now();
  // Emulated hardware measures the scenario at scene time = UTC - epoch (`emulate --epoch`):
  // with the same epoch the run knows the truth too. The scene then only judges the poses;
  // nothing of it reaches the estimator.
  std::optional<sim::Scene> truth;
  std::vector<std::size_t> truth_tool;
  if (setup.simulated && (one_stream || run_devices.all_simulated)) {
    truth = setup.world->scene();
    truth_tool = setup.session.scene_tool;
  } else if (a.scene_epoch_s) {
    auto scene = sim::load_scenario(config.simulation.scenario);
    if (!scene) {
      fmt::print(stderr, "error: --scene-epoch: simulation.scenario: {}\n", scene.error().message);
      return kExitInputError;
    }
    for (const ToolDefinition& tool : setup.session.tools) {
      const auto it = std::find_if(scene->tools.begin(), scene->tools.end(),
                                   [&](const sim::ToolSpec& t) { return t.name == tool.name; });
      if (it == scene->tools.end()) {
        fmt::print(stderr, "error: --scene-epoch: tool '{}' is not in scenario '{}' (its truth is unknown)\n",
                   tool.name, scene->name);
        return kExitInputError;
      }
      truth_tool.push_back(static_cast<std::size_t>(it - scene->tools.begin()));
    }
    truth = std::move(*scene);
  }
  const double truth_offset_s =
      a.scene_epoch_s ? std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count() -
                            std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count() -
                            *a.scene_epoch_s
                      : 0.0;
  std::optional<simdevices::SceneTruth> scene_truth;
  if (truth) scene_truth.emplace(std::move(*truth), std::move(truth_tool), options.reference_tool, truth_offset_s);
  const bool has_truth = scene_truth.has_value();

  // The server and the recorder: poses are stamped in UTC from the run's start.
  const double utc_start_s =
      std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
  io::RecordingInfo info = recording_info(setup);
  info.utc_start_s = utc_start_s;
  auto outputs =
      session::SessionOutputs::start(config.server, served_device_names(setup.session.tools, setup.reference_name),
                                     utc_start_s, config.output.record, info, config.simulation.speed == 0.0);
  if (!outputs) {
    fmt::print(stderr, "error: {}\n", outputs.error().message);
    return kExitInputError;
  }
  if ((*outputs)->port() != 0) {
    fmt::print("OpenIGTLink: serving on {}:{}\n", config.server.host, (*outputs)->port());
    std::fflush(stdout);
  }

  // 3. Sinks: the tallies (with the truth when there is one) and the CSV writer.
  const std::size_t tool_count = setup.session.tools.size();
  session::PoseTally tally(tool_count, options.fusion.limits.error_limit_mm,
                           scene_truth ? &*scene_truth : nullptr);
  std::unique_ptr<session::PoseCsvWriter> csv;
  if (!config.output.poses_csv.empty()) {
    std::vector<std::string> names;
    for (const ToolDefinition& tool : setup.session.tools) names.push_back(tool.name);
    auto opened = session::PoseCsvWriter::open(config.output.poses_csv, std::move(names), speed == 0.0);
    if (!opened) {
      fmt::print(stderr, "error: output.poses_csv: {}\n", opened.error().message);
      return kExitInputError;
    }
    csv = std::move(*opened);
  }
  session::SessionOutputs& session_out = **outputs;
  fusion::Pipeline pipeline(std::move(*engine), 4096, [&](std::span<const fusion::ToolPose> poses) {
    const std::span<const session::JudgedPose> judged = tally.add(poses);
    if (csv) {
      for (const session::JudgedPose& j : judged) csv->push(j);
    }
    session_out.on_poses(poses);
  });
  pipeline.set_sample_tap([&](const Sample& sample) { session_out.on_sample(sample); });
  pipeline.start();

  // 4. The devices: each tracker's frames into the pipeline, until the end or Ctrl-C.
  std::optional<StopSignal> stop_signal;
  stop_signal.emplace();
  std::atomic<double> sim_time{0.0};
  std::atomic<bool> devices_done{false};
  // Devices open one after another (a Flock of Birds takes 3 s to reset): frames of hardware
  // already tracking are let through only once all of it is, when the run begins (simulated
  // and replayed devices open at once and lose nothing).
  std::atomic<bool> feeding{!run_devices.hardware};
  std::vector<std::unique_ptr<devices::TrackerRunner>> runners;
  for (const RunDevice& d : run_devices.devices) {
    runners.push_back(
        std::make_unique<devices::TrackerRunner>(*d.tracker, [&pipeline, &d, &feeding](std::span<const Sample> f) {
          if (!feeding.load(std::memory_order_acquire)) return;
          for (const Sample& s : f) (void)pipeline.push(d.to_engine(s));
        }));
    Result<void> started = runners.back()->start();
    if (started && (d.driver == "fob" || d.driver == "ndi")) {
      // The device must be the one the calibration was made with.
      const devices::DeviceIdentity& id = runners.back()->identity();
      started = session::check_device_identity(d.role, id.model, id.serial, setup.calibration.calibration,
                                               config.calibration.file);
      if (started) {
        fmt::print("device {}: {}{}\n", d.role, id.model.empty() ? "model not reported" : id.model,
                   id.serial.empty() ? ", no serial number reported" : ", serial " + id.serial);
      } else {
        fmt::print(stderr, "error: {}\n", started.error().message);
      }
    } else if (!started) {
      fmt::print(stderr, "error: devices.{}: {}\n", d.role, started.error().message);
    }
    if (!started) {
      for (auto& r : runners) r->stop();
      pipeline.stop();
      (void)session_out.stop();
      if (csv) (void)csv->close();
      return kExitInputError;
    }
  }
  // The run's length counts from when every device tracks (a Flock of Birds takes 3 s to reset).
  const double t_begin = one_stream ? 0.0 : session_clock();
  feeding.store(true, std::memory_order_release);
  std::thread devices([&] {
    if (one_stream) {
      PacedFeed feed(pipeline, 0.0, /*from_first=*/false);
      simdevices::SimulatedStream stream(*setup.world, duration);
      Sample s;
      while (!stop_signal->requested() && stream.next(s)) {
        sim_time.store(stream.frame_true_s());
        feed.push(s);
      }
    } else {
      while (!stop_signal->requested() && session_clock() - t_begin < duration) {
        sim_time.store(std::min(session_clock() - t_begin, duration));
        std::this_thread::sleep_for(std::chrono::milliseconds(10));
      }
      for (auto& r : runners) r->stop();
      sim_time.store(std::min(session_clock() - t_begin, duration));
    }
    devices_done.store(true);
  });

  // 5. The view.
  std::string view = config.output.view;
  if (view == "auto") view = ::isatty(STDOUT_FILENO) ? "live" : "lines";
  const auto draw = [&](bool final_frame) {
    const fusion::PipelineStats ps = pipeline.stats();
    const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    const std::vector<session::ToolTally> t = tally.snapshot();
    std::string out;
    if (view == "live" && !final_frame) out += "\x1b[H\x1b[J";
    out += fmt::format("t = {:7.2f} s of {:.1f} s   wall {:6.1f} s   samples {}  dropped {}  latency p50 {:.0f} us p99 {:.0f} us\n",
                       sim_time.load(), duration, wall, ps.samples, ps.dropped, ps.latency_percentile_us(50.0),
                       ps.latency_percentile_us(99.0));
    if (view == "live" || final_frame) {
      out += fmt::format("  devices ({}): optical {} frames ({:.0f} Hz), EM {} cycles ({:.0f} Hz), unknown samples {}\n",
                         devices_done.load() ? "stopped" : "running", ps.engine.optical_frames,
                         sim_time.load() > 0 ? static_cast<double>(ps.engine.optical_frames) / sim_time.load() : 0.0,
                         ps.engine.em_frames,
                         sim_time.load() > 0 ? static_cast<double>(ps.engine.em_frames) / sim_time.load() : 0.0,
                         ps.engine.unknown);
      out += fmt::format("  {:<10} {:<8} {:<10} {:>9} {:>9} {:>8} {:>9}  {}\n", "tool", "source", "status", "bound/mm",
                         "error/mm", "Ok", "rate/Hz", "warnings");
    }
    for (std::size_t k = 0; k < t.size(); ++k) {
      const session::ToolTally& s = t[k];
      const double span = s.last_t - s.first_t;
      const double rate = span > 0 ? static_cast<double>(s.served) / span : 0.0;
      const double ok_share = 100.0 * s.ok_share();
      out += fmt::format("  {:<10} {:<8} {:<10} {:>9.2f} {:>9.2f} {:>7.1f}% {:>9.0f}  {}\n", setup.session.tools[k].name,
                         hybridtrack::to_string(s.last.pose.source), status_text(s.last.pose.status),
                         s.last.pose.error_bound_mm, s.last.error_mm, ok_share, rate, warnings_text(s.last.pose.flags));
    }
    fmt::print("{}", out);
    std::fflush(stdout);
  };
  auto next_line = std::chrono::steady_clock::now();
  while (!devices_done.load()) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    const auto now = std::chrono::steady_clock::now();
    if (view != "none" && now >= next_line) {
      draw(false);
      next_line = now + (view == "live" ? std::chrono::milliseconds(250) : std::chrono::milliseconds(1000));
    }
  }
  devices.join();
  pipeline.stop();
  const std::optional<ProcessMemory> memory_end = process_memory();
  const Result<void> recorded = session_out.stop();
  if (!recorded) fmt::print(stderr, "error: {}\n", recorded.error().message);
  const bool interrupted = stop_signal->requested();
  stop_signal.reset();
  if (csv) {
    if (auto closed = csv->close(); !closed) {
      fmt::print(stderr, "error: output.poses_csv: {}\n", closed.error().message);
      return kExitInputError;
    }
  }

  // 6. Summary.
  fmt::print("\n{} after {:.2f} s of {} time:\n", interrupted ? "interrupted" : "done", sim_time.load(),
             has_truth ? "simulated" : "session");
  draw(true);
  nlohmann::json devices_json = nlohmann::json::array();
  for (std::size_t k = 0; k < runners.size(); ++k) {
    const RunDevice& d = run_devices.devices[k];
    const devices::TrackerRunnerCounts c = runners[k]->counts();
    const std::string driver_counts = d.counts_text();
    fmt::print("  device {}: {} frames, {} Ok samples, {} not Ok, {} faults, {} reconnects{}{}\n", d.description,
               c.frames, c.ok_samples, c.other_samples, c.faults, c.reconnects, driver_counts.empty() ? "" : "; ",
               driver_counts);
    if (!c.last_error.empty()) fmt::print("    last fault: {}\n", c.last_error);
    devices_json.push_back({{"role", d.role},
                            {"driver", d.driver},
                            {"description", d.description},
                            {"frames", c.frames},
                            {"ok_samples", c.ok_samples},
                            {"other_samples", c.other_samples},
                            {"faults", c.faults},
                            {"reconnects", c.reconnects},
                            {"last_error", c.last_error},
                            {"driver_counts", driver_counts}});
  }
  if (!has_truth) fmt::print("  (no ground truth for these devices: the error columns are empty)\n");
  const fusion::PipelineStats ps = pipeline.stats();
  nlohmann::json summary;
  summary["scenario"] = setup.simulated ? setup.scene.name : "";
  summary["seed"] = setup.seed;
  summary["utc_start_s"] = utc_start_s;
  summary["mode"] = std::string(fusion::to_string(setup.mode));
  summary["calibration"] = setup.calibration.origin;
  summary["simulated_s"] = sim_time.load();
  summary["ground_truth"] = has_truth;
  summary["devices"] = devices_json;
  summary["interrupted"] = interrupted;
  summary["samples"] = ps.samples;
  summary["dropped"] = ps.dropped;
  summary["latency_p50_us"] = finite_or_null(ps.latency_percentile_us(50.0));
  summary["latency_p99_us"] = finite_or_null(ps.latency_percentile_us(99.0));
  if (memory_start && memory_end) {
    fmt::print("  memory (resident): {:.1f} MiB at the start, {:.1f} at the end; peak {:.1f}\n", memory_start->rss_mib,
               memory_end->rss_mib, memory_end->peak_rss_mib);
    summary["memory"] = {{"rss_start_mib", memory_start->rss_mib},
                         {"rss_end_mib", memory_end->rss_mib},
                         {"rss_peak_mib", memory_end->peak_rss_mib}};
  }
  fmt::print("  {:<10} {:>9} {:>8} {:>14} {:>13} {:>12} {:>12}\n", "tool", "served", "Ok", "Ok error mean", "Ok error max",
             "Ok > bound", "Ok > limit");
  const std::vector<session::ToolTally> final_tally = tally.snapshot();
  for (std::size_t k = 0; k < final_tally.size(); ++k) {
    const session::ToolTally& s = final_tally[k];
    const double mean = s.ok_error_mean_mm(has_truth);
    const double max_error = has_truth ? s.ok_error_max : std::numeric_limits<double>::quiet_NaN();
    const double share = s.ok_share();
    fmt::print("  {:<10} {:>9} {:>7.1f}% {:>11.3f} mm {:>10.3f} mm {:>12} {:>12}\n", setup.session.tools[k].name, s.served,
               100.0 * share, mean, max_error, s.ok_above_bound, s.ok_above_limit);
    summary["tools"][setup.session.tools[k].name] = {{"served", s.served},
                                                {"ok_share", finite_or_null(share)},
                                                {"ok_error_mean_mm", finite_or_null(mean)},
                                                {"ok_error_max_mm", finite_or_null(max_error)},
                                                {"ok_above_bound", s.ok_above_bound},
                                                {"ok_above_limit", s.ok_above_limit}};
  }
  const session::OutputFigures of = session_out.figures();
  if (of.server) {
    fmt::print("  OpenIGTLink {}:{}: {} clients, {} messages sent, {} dropped for slow clients, {} bad client messages\n",
               config.server.host, of.port, of.server->clients_accepted, of.server->messages_sent,
               of.server->messages_dropped,
               of.server->bad_crc + of.server->bad_header + of.server->oversized + of.server->unknown_type +
                   of.server->bad_body);
    summary["server"] = {{"port", of.port},
                         {"clients", of.server->clients_accepted},
                         {"messages_sent", of.server->messages_sent},
                         {"messages_dropped", of.server->messages_dropped},
                         {"bad_crc", of.server->bad_crc},
                         {"bad_header", of.server->bad_header},
                         {"oversized", of.server->oversized},
                         {"unknown_type", of.server->unknown_type}};
  }
  if (!of.record_path.empty()) {
    fmt::print("  {}\n", session::recorded_text(of));
    summary["record"] = {{"path", of.record_path},
                         {"frames", of.recorded_frames},
                         {"unwritten", of.record_unwritten},
                         {"dropped", of.record_dropped}};
  }
  if (!config.output.summary_json.empty()) {
    if (auto w = write_json_file(config.output.summary_json, summary); !w) {
      fmt::print(stderr, "error: output.summary_json: {}\n", w.error().message);
      return kExitInputError;
    }
  }
  return recorded ? kExitOk : kExitInputError;
}

}  // namespace

void add_run_command(CLI::App& app, int& exit_code) {
  auto args = std::make_shared<RunArgs>();
  CLI::App* cmd = app.add_subcommand(
      "run", "Run the hybrid tracker live (default: the simulated or-case, fused, with a live view)");
  cmd->add_option("--config", args->config, "Configuration file (TOML; see configs/hybridtrack.toml)")
      ->check(CLI::ExistingFile);
  cmd->add_option("--duration", args->duration_s, "Stop after S seconds of tracking")->check(positive_number());
  cmd->add_option("--speed", args->speed, "Real-time factor of the simulated devices (0: as fast as possible)")
      ->check(non_negative_number());
  cmd->add_option("--mode", args->mode, "Fusion mode")->check(CLI::IsMember({"fused", "arbitration"}));
  cmd->add_option("--view", args->view, "Terminal view")->check(CLI::IsMember({"auto", "live", "lines", "none"}));
  cmd->add_option("--seed", args->seed, "Noise seed of the run (default: the scene's seed + 1)");
  cmd->add_option("--calibration", args->calibration, "Calibration file instead of the start-up calibration")
      ->check(CLI::ExistingFile);
  cmd->add_option("--poses-csv", args->poses_csv, "Write every served pose (with the true error) as CSV");
  cmd->add_option("--summary-json", args->summary_json, "Write the run's summary as JSON");
  cmd->add_option("--record", args->record,
                  "Record every device sample and served pose (PLUS sequence file, .igs.mha) for replay");
  cmd->add_option("--igtl-port", args->igtl_port, "OpenIGTLink server port (default 18944; 0: any free port)")
      ->check(CLI::Range(0, 65535));
  cmd->add_flag("--no-server", args->no_server, "Do not serve poses over OpenIGTLink");
  cmd->add_option("--scene-epoch", args->scene_epoch_s,
                  "Devices emulated with `emulate --epoch E`: judge the poses against the scenario's truth at UTC - E");
  cmd->callback([args, &exit_code] { exit_code = run_live(*args); });
}

}  // namespace hybridtrack::app
