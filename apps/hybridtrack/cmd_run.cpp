// `hybridtrack run`: the main job, the hybrid tracker running live. With no configuration it
// runs the embedded default: the simulated `or-case` operating room, its start-up
// calibration (fitted once and then read from the cache), fused tracking of every tool, and
// a live terminal view. Threads: the simulated devices (one thread, paced in real time or
// `--speed` times faster) push samples into the pipeline's bounded queue; the fusion thread
// owns the engine; the main thread draws the view and watches for Ctrl-C; a writer thread
// writes `--poses-csv`. Exits after `--duration` (or the scenario's end) or on Ctrl-C.
#include <fmt/core.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "commands.hpp"
#include "hybridtrack/core/statistics.hpp"
#include "hybridtrack/experiments/sim_session.hpp"
#include "hybridtrack/fusion/bounded_queue.hpp"
#include "hybridtrack/fusion/pipeline.hpp"
#include "hybridtrack/io/run_config.hpp"
#include "hybridtrack/sim/scenarios.hpp"
#include "json_output.hpp"
#include "startup_calibration.hpp"

namespace hybridtrack::app {
namespace {

std::atomic<bool> g_stop{false};
extern "C" void on_signal(int) {
  g_stop.store(true);
}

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
};

/// A served pose with the truth beside it, for the view, the summary and the CSV.
struct Judged {
  fusion::ToolPose pose;
  double error_mm = 0.0;  ///< true error of the tool origin (mm)
};

/// Per-tool running figures (written by the fusion thread's sink, read by the view).
struct ToolTally {
  std::uint64_t served = 0, ok = 0, ok_above_bound = 0, ok_above_limit = 0;
  double ok_error_sum = 0.0, ok_error_max = 0.0;
  std::array<std::uint64_t, 4> by_source{};
  Judged last;
  double first_t = 0.0, last_t = 0.0;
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
  return w;
}

/// Applies the configuration's [fusion] and [devices] values over the defaults.
Result<void> apply_config(const io::RunConfig& c, const std::vector<fusion::EngineTool>& tools,
                          fusion::EngineOptions& o) {
  const io::FusionConfig& f = c.fusion;
  if (f.error_limit_mm) o.fusion.limits.error_limit_mm = *f.error_limit_mm;
  if (f.max_optical_age_s) o.fusion.limits.max_optical_age_s = *f.max_optical_age_s;
  if (f.max_em_age_s) o.fusion.limits.max_em_age_s = *f.max_em_age_s;
  if (f.missing_after_s) o.fusion.limits.missing_after_s = *f.missing_after_s;
  if (f.handover_s) o.fusion.handover_s = *f.handover_s;
  if (f.bias_time_constant_s) o.fusion.bias.time_constant_s = *f.bias_time_constant_s;
  if (c.optical.latency_s) o.optical_latency_s = *c.optical.latency_s;
  if (c.em.latency_s) o.em_latency_s = *c.em.latency_s;
  if (f.reference != "optical") {
    std::size_t r = 0;
    while (r < tools.size() && tools[r].name != f.reference) ++r;
    if (r == tools.size()) {
      return fail(ErrorCode::InvalidArgument,
                  fmt::format("fusion.reference: '{}' is not a tracked tool (use \"optical\" or a tool name)", f.reference));
    }
    if (!tools[r].optical_id) {
      return fail(ErrorCode::InvalidArgument, fmt::format("fusion.reference: '{}' has no LEDs", f.reference));
    }
    o.reference_tool = r;
  }
  return fusion::validate(o.fusion);
}

int run_live(const RunArgs& a) {
  // 1. Configuration: the file (or the defaults), then the command line over it.
  io::RunConfig config;
  if (!a.config.empty()) {
    auto read = io::read_run_config(a.config);
    if (!read) {
      fmt::print(stderr, "error: --config: {}\n", read.error().message);
      return kExitInputError;
    }
    config = std::move(*read);
  }
  if (a.duration_s) config.duration_s = *a.duration_s;
  if (a.speed) config.simulation.speed = *a.speed;
  if (a.mode) config.fusion.mode = *a.mode;
  if (a.view) config.output.view = *a.view;
  if (a.seed) config.simulation.seed = *a.seed;
  if (a.calibration) config.calibration.file = *a.calibration;
  if (a.poses_csv) config.output.poses_csv = *a.poses_csv;
  if (a.summary_json) config.output.summary_json = *a.summary_json;
  auto mode = fusion::parse_fusion_mode(config.fusion.mode);
  if (!mode) {
    fmt::print(stderr, "error: fusion.mode: {}\n", mode.error().message);
    return kExitInputError;
  }

  // 2. The world, its calibration and the engine.
  auto scene = sim::load_scenario(config.simulation.scenario);
  if (!scene) {
    fmt::print(stderr, "error: simulation.scenario: {}\n", scene.error().message);
    return kExitInputError;
  }
  fmt::print("hybridtrack run: {} (simulated), {} fusion\n", scene->name, fusion::to_string(*mode));
  StartupCalibrationRequest request;
  request.scenario = config.simulation.scenario;
  request.file = config.calibration.file;
  request.method = config.calibration.method;
  request.cache_dir = config.calibration.cache_dir;
  fmt::print("calibration: {} ...\n", request.file.empty() ? "start-up calibration of the scenario" : request.file);
  std::fflush(stdout);
  auto calibration = startup_calibration(*scene, request);
  if (!calibration) {
    fmt::print(stderr, "error: {}\n", calibration.error().message);
    return kExitInputError;
  }
  if (!calibration->warning.empty()) fmt::print(stderr, "warning: {}\n", calibration->warning);
  const field::Calibration& cal = calibration->calibration;
  fmt::print("calibration: {}: {} model, registration FRE {:.2f} mm, field CV RMS {:.2f} mm, p95 {:.2f} mm\n",
             calibration->origin, cal.method(), cal.registration.fre_rms_mm, cal.fit.cv_rms_mm, cal.fit.cv_p95_mm);

  sim::Scene run_scene = *scene;
  run_scene.seed = config.simulation.seed ? *config.simulation.seed : scene->seed + 1;
  const double duration = config.duration_s ? std::min(*config.duration_s, run_scene.duration_s) : run_scene.duration_s;
  auto world = sim::SimulatedWorld::create(run_scene);
  if (!world) {
    fmt::print(stderr, "error: {}\n", world.error().message);
    return kExitInputError;
  }
  auto session = experiments::make_sim_session(*world, config.tools.track);
  if (!session) {
    fmt::print(stderr, "error: tools.track: {}\n", session.error().message);
    return kExitInputError;
  }
  fusion::EngineOptions options = experiments::default_engine_options(*world, cal, *mode);
  if (config.fusion.calibrate_latency && !config.em.latency_s) {
    auto latency_world = sim::SimulatedWorld::create(*scene);
    if (!latency_world) {
      fmt::print(stderr, "error: {}\n", latency_world.error().message);
      return kExitInputError;
    }
    const double optical_latency = config.optical.latency_s ? *config.optical.latency_s : options.optical_latency_s;
    // The first 60 s of the calibration world (or-case: its free-hand sweep).
    auto latency = experiments::estimate_em_latency(*latency_world, optical_latency, 2.0, 62.0);
    if (!latency) {
      fmt::print(stderr, "error: fusion.calibrate_latency: {}\n", latency.error().message);
      return kExitNotUsable;
    }
    fmt::print("latency: EM {:.1f} ms by temporal calibration (optical {:.1f} ms)\n", 1000.0 * *latency,
               1000.0 * optical_latency);
    config.em.latency_s = *latency;
  }
  if (auto v = apply_config(config, session->tools, options); !v) {
    fmt::print(stderr, "error: {}\n", v.error().message);
    return kExitInputError;
  }
  auto engine = fusion::FusionEngine::create(session->tools, cal, options);
  if (!engine) {
    fmt::print(stderr, "error: {}\n", engine.error().message);
    return kExitInputError;
  }

  // 3. Sinks: tallies with the truth (the scene's trajectories are pure functions of time, so
  //    a copy can be evaluated on the fusion thread), and the CSV writer.
  const sim::Scene truth = world->scene();
  const Pose T_opt_world = truth.T_world_opt.inverse();
  const std::size_t tool_count = session->tools.size();
  std::mutex tally_mutex;
  std::vector<ToolTally> tally(tool_count);
  fusion::BoundedQueue<Judged> csv_queue(1 << 16);
  std::FILE* csv = nullptr;
  if (!config.output.poses_csv.empty()) {
    csv = std::fopen(config.output.poses_csv.c_str(), "w");
    if (csv == nullptr) {
      fmt::print(stderr, "error: output.poses_csv: cannot open {} for writing\n", config.output.poses_csv);
      return kExitInputError;
    }
    fmt::print(csv, "t,tool,source,status,x,y,z,qw,qx,qy,qz,error_bound_mm,age_s,flags,true_error_mm\n");
  }
  const auto judge = [&](std::span<const fusion::ToolPose> poses) {
    const double t = poses[0].t_s;
    Pose T_ref_opt;
    if (options.reference_tool) {
      T_ref_opt = (T_opt_world * truth.tools[session->scene_tool[*options.reference_tool]].T_world_tool.pose_at(t))
                      .inverse();
    }
    std::lock_guard lock(tally_mutex);
    for (std::size_t k = 0; k < poses.size(); ++k) {
      Pose T_true = T_opt_world * truth.tools[session->scene_tool[k]].T_world_tool.pose_at(t);
      if (options.reference_tool && k != *options.reference_tool) T_true = T_ref_opt * T_true;
      const Judged j{poses[k], (poses[k].T_ref_tool.translation() - T_true.translation()).norm()};
      ToolTally& s = tally[k];
      if (s.served == 0) s.first_t = t;
      s.last_t = t;
      ++s.served;
      ++s.by_source[static_cast<std::size_t>(j.pose.source)];
      if (j.pose.status == TrackingStatus::Ok) {
        ++s.ok;
        s.ok_error_sum += j.error_mm;
        s.ok_error_max = std::max(s.ok_error_max, j.error_mm);
        if (j.error_mm > j.pose.error_bound_mm) ++s.ok_above_bound;
        if (j.error_mm > options.fusion.limits.error_limit_mm) ++s.ok_above_limit;
      }
      s.last = j;
      if (csv != nullptr) (void)csv_queue.push(j);
    }
  };
  std::thread writer;
  if (csv != nullptr) {
    writer = std::thread([&] {
      Judged j;
      for (;;) {
        if (!csv_queue.pop(j, std::chrono::milliseconds(100))) {
          if (csv_queue.closed()) break;
          continue;
        }
        const Eigen::Vector3d& x = j.pose.T_ref_tool.translation();
        const Eigen::Quaterniond q = j.pose.T_ref_tool.rotation();
        fmt::print(csv, "{:.6f},{},{},{},{:.4f},{:.4f},{:.4f},{:.7f},{:.7f},{:.7f},{:.7f},{:.4f},{:.4f},{},{:.4f}\n",
                   j.pose.t_s, session->tools[j.pose.tool].name, hybridtrack::to_string(j.pose.source),
                   status_text(j.pose.status), x.x(), x.y(), x.z(), q.w(), q.x(), q.y(), q.z(), j.pose.error_bound_mm,
                   j.pose.age_s, j.pose.flags, j.error_mm);
      }
    });
  }

  fusion::Pipeline pipeline(std::move(*engine), 4096, judge);
  pipeline.start();

  // 4. The devices: the simulated world's samples at their host times (scaled by speed).
  g_stop.store(false);
  std::signal(SIGINT, on_signal);
  std::signal(SIGTERM, on_signal);
  std::atomic<double> sim_time{0.0};
  std::atomic<bool> devices_done{false};
  const double speed = config.simulation.speed;
  const auto start = std::chrono::steady_clock::now();
  std::thread devices([&] {
    experiments::SimulatedStream stream(*world, duration);
    Sample s;
    while (!g_stop.load() && stream.next(s)) {
      if (speed > 0.0) {
        const auto due = start + std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                                     std::chrono::duration<double>(s.time.host_s / speed));
        std::this_thread::sleep_until(due);
      }
      sim_time.store(stream.frame_true_s());
      (void)pipeline.push(s);
    }
    devices_done.store(true);
  });

  // 5. The view.
  std::string view = config.output.view;
  if (view == "auto") view = ::isatty(STDOUT_FILENO) ? "live" : "lines";
  const auto draw = [&](bool final_frame) {
    const fusion::PipelineStats ps = pipeline.stats();
    const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    std::vector<ToolTally> t;
    {
      std::lock_guard lock(tally_mutex);
      t = tally;
    }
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
      const ToolTally& s = t[k];
      const double span = s.last_t - s.first_t;
      const double rate = span > 0 ? static_cast<double>(s.served) / span : 0.0;
      const double ok_share = s.served ? 100.0 * static_cast<double>(s.ok) / static_cast<double>(s.served) : 0.0;
      out += fmt::format("  {:<10} {:<8} {:<10} {:>9.2f} {:>9.2f} {:>7.1f}% {:>9.0f}  {}\n", session->tools[k].name,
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
  csv_queue.close();
  if (writer.joinable()) writer.join();
  std::signal(SIGINT, SIG_DFL);
  std::signal(SIGTERM, SIG_DFL);
  const bool interrupted = g_stop.load();
  if (csv != nullptr && std::fclose(csv) != 0) {
    fmt::print(stderr, "error: output.poses_csv: writing {} failed\n", config.output.poses_csv);
    return kExitInputError;
  }

  // 6. Summary.
  fmt::print("\n{} after {:.2f} s of simulated time:\n", interrupted ? "interrupted" : "done", sim_time.load());
  draw(true);
  const fusion::PipelineStats ps = pipeline.stats();
  nlohmann::json summary;
  summary["scenario"] = scene->name;
  summary["seed"] = run_scene.seed;
  summary["mode"] = std::string(fusion::to_string(*mode));
  summary["calibration"] = calibration->origin;
  summary["simulated_s"] = sim_time.load();
  summary["interrupted"] = interrupted;
  summary["samples"] = ps.samples;
  summary["dropped"] = ps.dropped;
  summary["latency_p50_us"] = finite_or_null(ps.latency_percentile_us(50.0));
  summary["latency_p99_us"] = finite_or_null(ps.latency_percentile_us(99.0));
  fmt::print("  {:<10} {:>9} {:>8} {:>14} {:>13} {:>12} {:>12}\n", "tool", "served", "Ok", "Ok error mean", "Ok error max",
             "Ok > bound", "Ok > limit");
  for (std::size_t k = 0; k < tally.size(); ++k) {
    const ToolTally& s = tally[k];
    const double mean = s.ok ? s.ok_error_sum / static_cast<double>(s.ok) : std::numeric_limits<double>::quiet_NaN();
    const double share = s.served ? static_cast<double>(s.ok) / static_cast<double>(s.served) : 0.0;
    fmt::print("  {:<10} {:>9} {:>7.1f}% {:>11.3f} mm {:>10.3f} mm {:>12} {:>12}\n", session->tools[k].name, s.served,
               100.0 * share, mean, s.ok_error_max, s.ok_above_bound, s.ok_above_limit);
    summary["tools"][session->tools[k].name] = {{"served", s.served},
                                                {"ok_share", finite_or_null(share)},
                                                {"ok_error_mean_mm", finite_or_null(mean)},
                                                {"ok_error_max_mm", finite_or_null(s.ok_error_max)},
                                                {"ok_above_bound", s.ok_above_bound},
                                                {"ok_above_limit", s.ok_above_limit}};
  }
  if (!config.output.summary_json.empty()) {
    if (auto w = write_json_file(config.output.summary_json, summary); !w) {
      fmt::print(stderr, "error: output.summary_json: {}\n", w.error().message);
      return kExitInputError;
    }
  }
  return kExitOk;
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
  cmd->callback([args, &exit_code] { exit_code = run_live(*args); });
}

}  // namespace hybridtrack::app
