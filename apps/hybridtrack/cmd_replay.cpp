// `hybridtrack replay FILE`: feeds a recording back through the fusion pipeline, at the
// recorded speed (`--speed 1`), faster, or as fast as possible (`--speed 0`), optionally
// serving the poses over OpenIGTLink (`--serve`) as a live run would. A hybridtrack
// recording (`run --record`) is re-run with its scenario's tools (of real devices: the tool
// files and calibration of `--config`) and the calibration and fusion settings given now (`--calibration`, `--mode`, `--config`), and the poses served
// now are compared with those recorded: the same settings give the same poses and statuses.
// A PLUS file recorded by other software is imported as optical-only tracking. `--repeat N`
// plays the recording N times back to back, each pass's times shifted past the last one's
// end (plus a second without samples), so that a 600 s recording soaks the engine, the
// server and the recorder for N times as long; the summary gives each pass's Ok share and
// the process's memory at the start, after the first pass and at the end.
#include <fmt/core.h>
#include <malloc.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "commands.hpp"
#include "hybridtrack/fusion/pipeline.hpp"
#include "hybridtrack/io/recording.hpp"
#include "hybridtrack/session/session_outputs.hpp"
#include "json_output.hpp"
#include "process_memory.hpp"
#include "run_setup.hpp"
#include "session_feed.hpp"

namespace hybridtrack::app {
namespace {

struct ReplayArgs {
  std::string file;
  std::string config;
  double speed = 1.0;
  bool serve = false;
  std::optional<std::uint16_t> igtl_port;
  std::optional<std::string> mode;
  std::optional<std::string> calibration;
  std::optional<std::string> record;
  std::optional<std::string> summary_json;
  double optical_rms_mm = 0.25;
  unsigned repeat = 1;
};

/// Gap between repeated passes without samples (s): the tools jump back to where the
/// recording starts, as after a reconnect.
constexpr double kRepeatGapS = 1.0;

/// The engine inputs of a replay.
struct ReplayEngine {
  std::vector<ToolDefinition> tools;
  fusion::EngineOptions options;
  field::Calibration calibration;
  std::string calibration_origin;
  fusion::FusionMode mode = fusion::FusionMode::Fused;
  std::vector<std::string> device_names;
  io::RecordingInfo info;  ///< for a new recording
};

/// A hybridtrack recording with the calibration and settings of now: of a simulated session,
/// its scenario's tools; of real devices, the tool files and calibration of `--config` (the
/// configuration of the devices it recorded; their drivers are not opened).
std::expected<ReplayEngine, int> engine_for_recording(const io::Recording& recording, const ReplayArgs& a) {
  auto loaded = load_run_config(a.config);
  if (!loaded) return std::unexpected(loaded.error());
  session::RunConfig config = std::move(*loaded);
  const io::RecordingInfo& info = recording.info;
  const bool of_devices = info.scenario.empty();
  if (of_devices && config.optical.driver == "sim" && config.em.driver == "sim") {
    fmt::print(stderr,
               "error: {}: a recording of real devices names no scenario: give the run configuration of the devices "
               "it recorded (--config, e.g. the run.toml `hybridtrack calibrate-session` wrote, with tools.files and "
               "calibration.file)\n",
               a.file);
    return std::unexpected(kExitInputError);
  }
  if (!of_devices) {
    config.simulation.scenario = info.scenario;
    config.simulation.seed = info.seed;
    config.tools.track.clear();
    for (const io::RecordingTool& tool : info.tools) config.tools.track.push_back(tool.name);
  }
  config.fusion.mode = a.mode ? *a.mode : info.mode;
  config.fusion.reference = info.reference == "Tracker" ? "optical" : info.reference;
  if (a.calibration) config.calibration.file = *a.calibration;
  auto setup = prepare_run(config);
  if (!setup) return std::unexpected(setup.error());
  const std::string tools_from =
      of_devices ? std::string("the configuration's tool files") : fmt::format("scenario '{}'", info.scenario);
  if (setup->session.tools.size() != info.tools.size()) {
    fmt::print(stderr, "error: {}: the recording has {} tools, {} {}\n", a.file, info.tools.size(), tools_from,
               setup->session.tools.size());
    return std::unexpected(kExitInputError);
  }
  for (std::size_t k = 0; k < info.tools.size(); ++k) {
    const ToolDefinition& now = setup->session.tools[k];
    const io::RecordingTool& then = info.tools[k];
    if (!io::same_channels(then, now)) {
      fmt::print(stderr, "error: {}: tool {} of the recording is '{}' with other channels than in {} ('{}')\n",
                 a.file, k + 1, then.name, tools_from, now.name);
      return std::unexpected(kExitInputError);
    }
  }
  if (setup->options.optical_device != info.optical_device || setup->options.em_device != info.em_device) {
    fmt::print(stderr, "error: {}: device ids {}/{} differ from {}/{} of {}\n", a.file, info.optical_device,
               info.em_device, setup->options.optical_device, setup->options.em_device, tools_from);
    return std::unexpected(kExitInputError);
  }
  ReplayEngine e;
  e.tools = setup->session.tools;
  e.options = setup->options;
  e.calibration = setup->calibration.calibration;
  e.calibration_origin = setup->calibration.origin;
  e.mode = setup->mode;
  e.device_names = served_device_names(setup->session.tools, setup->reference_name);
  e.info = recording_info(*setup);
  return e;
}

/// A PLUS file from other software: optical-only tools, no EM, no calibration needed.
std::expected<ReplayEngine, int> engine_for_import(const io::Recording& recording, const ReplayArgs& a) {
  auto loaded = load_run_config(a.config);
  if (!loaded) return std::unexpected(loaded.error());
  const session::RunConfig config = std::move(*loaded);
  ReplayEngine e;
  auto mode = fusion::parse_fusion_mode(a.mode ? *a.mode : config.fusion.mode);
  if (!mode) {
    fmt::print(stderr, "error: --mode: {}\n", mode.error().message);
    return std::unexpected(kExitInputError);
  }
  e.mode = *mode;
  e.options.fusion.mode = e.mode;
  e.options.optical_device = recording.info.optical_device;
  e.options.em_device = recording.info.optical_device + 1;
  e.calibration_origin = "none (optical only)";
  std::string reference = "Tracker";
  for (std::size_t k = 0; k < recording.info.tools.size(); ++k) {
    const io::RecordingTool& tool = recording.info.tools[k];
    ToolDefinition imported;
    imported.name = tool.name;
    if (tool.optical_id) {
      imported.optical = ToolOpticalPart{};
      imported.optical->channel = *tool.optical_id;
    }
    e.tools.push_back(std::move(imported));
    if (config.fusion.reference == tool.name) {
      e.options.reference_tool = k;
      reference = tool.name;
    }
  }
  if (config.fusion.reference != "optical" && !e.options.reference_tool) {
    fmt::print(stderr, "error: fusion.reference: '{}' is not a tool of {}\n", config.fusion.reference, a.file);
    return std::unexpected(kExitInputError);
  }
  e.device_names = served_device_names(e.tools, reference);
  e.info = recording.info;
  e.info.mode = std::string(fusion::to_string(e.mode));
  e.info.reference = reference;
  return e;
}

/// Served now versus recorded then, over the pose sets both have.
struct Comparison {
  std::size_t sets_compared = 0;
  std::size_t poses = 0;
  std::size_t status_differs = 0;
  std::size_t source_differs = 0;
  double max_position_mm = 0.0;  ///< over poses Ok in both
  double max_angle_deg = 0.0;
};

Comparison compare(const std::vector<std::vector<ToolPose>>& now, const std::vector<std::vector<ToolPose>>& then) {
  Comparison c;
  for (std::size_t i = 0; i < std::min(now.size(), then.size()); ++i) {
    ++c.sets_compared;
    for (std::size_t k = 0; k < std::min(now[i].size(), then[i].size()); ++k) {
      const ToolPose& a = now[i][k];
      const ToolPose& b = then[i][k];
      ++c.poses;
      if (a.status != b.status) ++c.status_differs;
      if (a.source != b.source) ++c.source_differs;
      if (a.status == TrackingStatus::Ok && b.status == TrackingStatus::Ok) {
        c.max_position_mm = std::max(c.max_position_mm, translation_distance_mm(a.T_ref_tool, b.T_ref_tool));
        c.max_angle_deg = std::max(c.max_angle_deg, rotation_distance_deg(a.T_ref_tool, b.T_ref_tool));
      }
    }
  }
  return c;
}

/// Per tool: served and Ok counts of a list of pose sets.
struct OkCount {
  std::size_t served = 0, ok = 0;
};
std::vector<OkCount> count_ok(const std::vector<std::vector<ToolPose>>& sets, std::size_t tools) {
  std::vector<OkCount> c(tools);
  for (const auto& set : sets) {
    for (const ToolPose& p : set) {
      if (p.tool >= tools) continue;
      ++c[p.tool].served;
      if (p.status == TrackingStatus::Ok) ++c[p.tool].ok;
    }
  }
  return c;
}

double share(const OkCount& c) {
  return c.served ? 100.0 * static_cast<double>(c.ok) / static_cast<double>(c.served) : 0.0;
}

int run_replay(const ReplayArgs& a) {
  auto read = io::read_recording(a.file);
  if (!read) {
    fmt::print(stderr, "error: {}\n", read.error().message);
    return kExitInputError;
  }
  const io::Recording& recording = *read;
  // Parsing the text took several times the recording's size in small blocks; give them back
  // (glibc keeps freed heap otherwise, and the resident set would stay at the parse's peak).
  ::malloc_trim(0);
  fmt::print("hybridtrack replay: {}: {} samples, {} recorded pose sets{}\n", a.file, recording.sample_count(),
             recording.pose_set_count(), recording.imported ? " (imported PLUS file: optical only)" : "");
  if (recording.skipped_frames > 0) {
    fmt::print("  {} frames without a usable event were skipped\n", recording.skipped_frames);
  }
  auto prepared = recording.imported ? engine_for_import(recording, a) : engine_for_recording(recording, a);
  if (!prepared) return prepared.error();
  ReplayEngine& setup = *prepared;
  auto engine = fusion::FusionEngine::create(setup.tools, setup.calibration, setup.options);
  if (!engine) {
    fmt::print(stderr, "error: {}\n", engine.error().message);
    return kExitInputError;
  }
  fmt::print("  {} fusion, calibration {}\n", fusion::to_string(setup.mode), setup.calibration_origin);
  if (recording.imported) {
    fmt::print("  the file states no accuracy: optical poses are taken as {:.2f} mm RMS (--optical-rms-mm)\n",
               a.optical_rms_mm);
  }

  session::ServerConfig server;
  server.enabled = a.serve;
  if (a.igtl_port) server.port = *a.igtl_port;
  const double utc_start_s =
      std::isfinite(recording.info.utc_start_s)
          ? recording.info.utc_start_s
          : std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
  io::RecordingInfo info = setup.info;
  info.utc_start_s = utc_start_s;
  auto outputs = session::SessionOutputs::start(server, setup.device_names, utc_start_s,
                                                a.record ? *a.record : std::string(), info, a.speed == 0.0);
  if (!outputs) {
    fmt::print(stderr, "error: {}\n", outputs.error().message);
    return kExitInputError;
  }
  session::SessionOutputs& out = **outputs;
  if (out.port() != 0) {
    fmt::print("OpenIGTLink: serving on {}:{}\n", server.host, out.port());
    std::fflush(stdout);
  }

  // Host-time span of the recording's samples: pass k's times are shifted by k * period.
  double t_first = std::numeric_limits<double>::infinity(), t_last = -t_first;
  for (const io::RecordedEvent& e : recording.events) {
    for (const Sample& s : e.samples) {
      if (!std::isfinite(s.time.host_s)) continue;
      t_first = std::min(t_first, s.time.host_s);
      t_last = std::max(t_last, s.time.host_s);
    }
  }
  const double period = std::isfinite(t_first) ? t_last - t_first + kRepeatGapS : 0.0;
  const std::size_t tool_count = setup.tools.size();

  // The first pass's pose sets (compared with the recorded ones) and every pass's Ok counts;
  // later passes are only counted, so memory does not grow with --repeat.
  std::mutex served_mutex;
  std::vector<std::vector<ToolPose>> served;
  served.reserve(recording.pose_set_count() + 16);
  std::vector<std::vector<OkCount>> pass_ok(a.repeat, std::vector<OkCount>(tool_count));
  std::size_t served_sets = 0;
  fusion::Pipeline pipeline(std::move(*engine), 4096, [&](std::span<const ToolPose> poses) {
    {
      std::lock_guard lock(served_mutex);
      ++served_sets;
      const double t = poses.empty() ? t_first : poses.front().t_s;
      const double k = period > 0.0 && std::isfinite(t) ? std::floor((t - t_first) / period) : 0.0;
      const auto pass = static_cast<std::size_t>(std::clamp(k, 0.0, static_cast<double>(a.repeat - 1)));
      if (pass == 0) served.emplace_back(poses.begin(), poses.end());
      for (const ToolPose& p : poses) {
        if (p.tool >= tool_count) continue;
        ++pass_ok[pass][p.tool].served;
        if (p.status == TrackingStatus::Ok) ++pass_ok[pass][p.tool].ok;
      }
    }
    out.on_poses(poses);
  });
  pipeline.set_sample_tap([&](const Sample& sample) { out.on_sample(sample); });
  pipeline.start();

  std::optional<StopSignal> stop_signal;
  stop_signal.emplace();
  PacedFeed feed(pipeline, a.speed, /*from_first=*/true);
  const auto start = feed.start();
  const std::optional<ProcessMemory> memory_start = process_memory();
  std::optional<ProcessMemory> memory_after_first;
  std::size_t fed = 0;
  for (unsigned pass = 0; pass < a.repeat && !stop_signal->requested(); ++pass) {
    const double shift = pass * period;
    for (const io::RecordedEvent& e : recording.events) {
      if (stop_signal->requested()) break;
      if (e.kind != io::RecordedEvent::Kind::Samples) continue;
      for (Sample s : e.samples) {
        // Other software's files say nothing of the accuracy: assume the tracker's (a pose
        // without an error estimate is never trusted).
        if (recording.imported && !std::isfinite(s.error_mm)) s.error_mm = a.optical_rms_mm;
        s.time.host_s += shift;
        s.time.device_s += shift;
        feed.push(s);
        ++fed;
      }
    }
    if (pass == 0) memory_after_first = process_memory();
  }
  pipeline.stop();
  const Result<void> recorded = out.stop();
  if (!recorded) fmt::print(stderr, "error: {}\n", recorded.error().message);
  const bool interrupted = stop_signal->requested();
  stop_signal.reset();
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  const fusion::PipelineStats ps = pipeline.stats();
  const std::optional<ProcessMemory> memory_end = process_memory();

  fmt::print("{} after {} of {} samples in {:.2f} s: {} pose sets served, {} samples dropped\n",
             interrupted ? "interrupted" : "done", fed, recording.sample_count() * a.repeat, wall, served_sets,
             ps.dropped);
  nlohmann::json summary;
  summary["file"] = a.file;
  summary["imported"] = recording.imported;
  summary["mode"] = std::string(fusion::to_string(setup.mode));
  summary["calibration"] = setup.calibration_origin;
  summary["samples"] = fed;
  if (recording.imported) summary["assumed_optical_rms_mm"] = a.optical_rms_mm;
  summary["dropped"] = ps.dropped;
  summary["served_sets"] = served_sets;
  summary["repeat"] = a.repeat;
  summary["recorded_sets"] = recording.pose_set_count();
  std::vector<std::vector<ToolPose>> then;
  for (const io::RecordedEvent& e : recording.events) {
    if (e.kind == io::RecordedEvent::Kind::Poses) then.push_back(e.poses);
  }
  const std::vector<OkCount>& now_ok = pass_ok[0];  // the first pass
  std::vector<OkCount> then_ok = count_ok(then, setup.tools.size());
  if (recording.imported) {  // the file's own statuses, per tool
    for (const io::RecordedEvent& e : recording.events) {
      for (const Sample& smp : e.samples) {
        for (std::size_t k = 0; k < setup.tools.size(); ++k) {
          if (optical_channel(setup.tools[k]) != smp.sensor_id) continue;
          ++then_ok[k].served;
          if (smp.status == TrackingStatus::Ok) ++then_ok[k].ok;
        }
      }
    }
  }
  fmt::print("  {:<12} {:>10} {:>10}\n", "Ok share", recording.imported ? "in file" : "recorded", "replayed");
  for (std::size_t k = 0; k < setup.tools.size(); ++k) {
    fmt::print("  {:<12} {:>9.2f}% {:>9.2f}%\n", setup.tools[k].name, share(then_ok[k]), share(now_ok[k]));
    summary["tools"][setup.tools[k].name] = {{"recorded_served", then_ok[k].served},
                                             {"recorded_ok", then_ok[k].ok},
                                             {"replayed_served", now_ok[k].served},
                                             {"replayed_ok", now_ok[k].ok}};
  }
  if (a.repeat > 1) {
    fmt::print("  Ok share per pass (period {:.1f} s):", period);
    for (unsigned p = 0; p < a.repeat; ++p) fmt::print(" {}", p + 1);
    fmt::print("\n");
    for (std::size_t k = 0; k < tool_count; ++k) {
      fmt::print("  {:<12}", setup.tools[k].name);
      nlohmann::json shares = nlohmann::json::array();
      for (unsigned p = 0; p < a.repeat; ++p) {
        fmt::print(" {:.2f}%", share(pass_ok[p][k]));
        shares.push_back(share(pass_ok[p][k]) / 100.0);
      }
      fmt::print("\n");
      summary["tools"][setup.tools[k].name]["ok_share_per_pass"] = shares;
    }
  }
  if (memory_start && memory_after_first && memory_end) {
    fmt::print("  memory (resident): {:.1f} MiB at the start, {:.1f} after the first pass, {:.1f} at the end; peak {:.1f}\n",
               memory_start->rss_mib, memory_after_first->rss_mib, memory_end->rss_mib, memory_end->peak_rss_mib);
    summary["memory"] = {{"rss_start_mib", memory_start->rss_mib},
                         {"rss_after_first_pass_mib", memory_after_first->rss_mib},
                         {"rss_end_mib", memory_end->rss_mib},
                         {"rss_peak_mib", memory_end->peak_rss_mib}};
  }
  if (!then.empty()) {
    const Comparison c = compare(served, then);
    fmt::print(
        "  compared {} pose sets ({} poses): status differs in {}, source in {}; "
        "Ok in both: position differs by at most {:.3g} mm, rotation by {:.3g} deg\n",
        c.sets_compared, c.poses, c.status_differs, c.source_differs, c.max_position_mm, c.max_angle_deg);
    summary["compared_sets"] = c.sets_compared;
    summary["compared_poses"] = c.poses;
    summary["status_differs"] = c.status_differs;
    summary["source_differs"] = c.source_differs;
    summary["max_position_difference_mm"] = c.max_position_mm;
    summary["max_rotation_difference_deg"] = c.max_angle_deg;
  }
  const session::OutputFigures of = out.figures();
  if (of.server) {
    fmt::print("  OpenIGTLink port {}: {} clients, {} messages sent\n", of.port, of.server->clients_accepted,
               of.server->messages_sent);
  }
  if (!of.record_path.empty()) fmt::print("  {}\n", session::recorded_text(of));
  if (a.summary_json) {
    if (auto w = write_json_file(*a.summary_json, summary); !w) {
      fmt::print(stderr, "error: --summary-json: {}\n", w.error().message);
      return kExitInputError;
    }
  }
  return recorded ? kExitOk : kExitInputError;
}

}  // namespace

void add_replay_command(CLI::App& app, int& exit_code) {
  auto args = std::make_shared<ReplayArgs>();
  CLI::App* cmd = app.add_subcommand(
      "replay", "Feed a recording (run --record, or a PLUS .igs.mha file) back through the fusion pipeline");
  cmd->add_option("file", args->file, "Recording (PLUS sequence metafile)")->required()->check(CLI::ExistingFile);
  cmd->add_option("--speed", args->speed, "Real-time factor (1: as recorded; 0: as fast as possible)")
      ->check(non_negative_number());
  cmd->add_flag("--serve", args->serve, "Serve the replayed poses over OpenIGTLink");
  cmd->add_option("--igtl-port", args->igtl_port, "OpenIGTLink server port (default 18944; 0: any free port)")
      ->check(CLI::Range(0, 65535));
  cmd->add_option("--config", args->config, "Configuration file whose calibration and fusion settings apply")
      ->check(CLI::ExistingFile);
  cmd->add_option("--mode", args->mode, "Fusion mode (default: the recording's)")
      ->check(CLI::IsMember({"fused", "arbitration"}));
  cmd->add_option("--calibration", args->calibration, "Calibration file instead of the start-up calibration")
      ->check(CLI::ExistingFile);
  cmd->add_option("--record", args->record, "Record the replay (samples and the poses served now)");
  cmd->add_option("--summary-json", args->summary_json, "Write the replay's figures as JSON");
  cmd->add_option("--optical-rms-mm", args->optical_rms_mm,
                  "Imported PLUS files: the optical tracker's RMS error assumed for poses without one (mm)")
      ->check(positive_number());
  cmd->add_option("--repeat", args->repeat,
                  "Play the recording N times back to back (a soak test; the first pass is compared)")
      ->check(CLI::Range(1u, 100000u));
  cmd->callback([args, &exit_code] { exit_code = run_replay(*args); });
}

}  // namespace hybridtrack::app
