// `hybridtrack collect`: records synchronised EM and optical samples from the configured
// devices (real, emulated or replayed; never simulated) for calibrating them, with a live
// view of what the calibration still needs: the dwells found (the tools held still), the
// coverage of the working volume, the rotation spread hand-eye calibration needs and the
// jitter measured. It stops by itself when every target is met, after --duration, at the end
// of replayed recordings, or on Ctrl-C, and loses nothing collected: every sample is in
// optical.csv / em.csv (device CSV, flushed twice a second), every dwell in dwells.csv and
// the session in collect.json. `hybridtrack calibrate-session DIR` makes the tool files and
// the calibration file from the folder.
#include <fmt/core.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "commands.hpp"
#include "hybridtrack/devices/drivers/tracker_runner.hpp"
#include "hybridtrack/io/device_csv.hpp"
#include "hybridtrack/io/text_file.hpp"
#include "hybridtrack/session/collector.hpp"
#include "hybridtrack/session/device_session.hpp"
#include "hybridtrack/session/dwell_records_csv.hpp"
#include "json_output.hpp"
#include "run_devices.hpp"
#include "run_setup.hpp"
#include "session_feed.hpp"

namespace hybridtrack::app {
namespace {

struct CollectArgs {
  std::string config;
  std::string out;
  std::optional<double> duration_s;
  double speed = 1.0;
  session::CollectTargets targets;
  std::string view = "auto";
};

/// An open CSV file samples are appended to.
class SampleFile {
 public:
  bool open(const std::filesystem::path& path) {
    path_ = path;
    file_ = std::fopen(path.c_str(), "w");
    return file_ != nullptr;
  }
  ~SampleFile() {
    if (file_ != nullptr) (void)std::fclose(file_);
  }
  SampleFile() = default;
  SampleFile(const SampleFile&) = delete;
  SampleFile& operator=(const SampleFile&) = delete;
  /// Appends `samples` (their session time as t); false when the write failed.
  bool append(std::span<const Sample> samples) {
    if (samples.empty() && !first_) return ok_;
    const std::string text = io::format_device_csv(samples, first_);
    first_ = false;
    ok_ = ok_ && std::fwrite(text.data(), 1, text.size(), file_) == text.size();
    return ok_;
  }
  bool flush() { return ok_ = ok_ && std::fflush(file_) == 0; }
  bool close() {
    const bool closed = std::fclose(file_) == 0;
    file_ = nullptr;
    return ok_ && closed;
  }
  [[nodiscard]] const std::filesystem::path& path() const { return path_; }

 private:
  std::FILE* file_ = nullptr;
  std::filesystem::path path_;
  bool first_ = true;
  bool ok_ = true;
};

std::string bar(double share) {
  const int n = static_cast<int>(share * 30.0 + 0.5);
  return "[" + std::string(static_cast<std::size_t>(n), '#') + std::string(static_cast<std::size_t>(30 - n), '-') + "]";
}

int run_collect(const CollectArgs& a) {
  auto loaded = load_run_config(a.config);
  if (!loaded) return loaded.error();
  session::RunConfig config = std::move(*loaded);
  if (config.optical.driver == "sim" || config.em.driver == "sim") {
    fmt::print(stderr,
               "error: devices.{}.driver \"sim\": collect records the user's devices (real, emulated or replayed); "
               "a simulated room's calibration pairs come from `hybridtrack simulate`\n",
               config.optical.driver == "sim" ? "optical" : "em");
    return kExitInputError;
  }
  if (config.tools.files.empty()) {
    fmt::print(stderr, "error: tools.files: collect needs a tool file per tool (name, optical channel, EM sensors and "
                       "their channels; docs/file-formats.md)\n");
    return kExitInputError;
  }
  auto tools = session::read_tool_files(config.tools.files);
  if (!tools) {
    fmt::print(stderr, "error: {}\n", tools.error().message);
    return kExitInputError;
  }
  session::CollectOptions options;
  options.targets = a.targets;
  auto collector = session::Collector::create(*tools, options);
  if (!collector) {
    fmt::print(stderr, "error: {}\n", collector.error().message);
    return kExitInputError;
  }
  std::error_code ec;
  const std::filesystem::path dir(a.out);
  std::filesystem::create_directories(dir, ec);
  if (ec) {
    fmt::print(stderr, "error: --out: cannot create {}: {}\n", dir.string(), ec.message());
    return kExitInputError;
  }
  SampleFile optical_file, em_file;
  if (!optical_file.open(dir / "optical.csv") || !em_file.open(dir / "em.csv")) {
    fmt::print(stderr, "error: --out: cannot write the sample files in {}\n", dir.string());
    return kExitInputError;
  }

  // The devices, as `run` makes them: the tool files' channels as sensor ids.
  RunSetup setup;
  setup.simulated = false;
  setup.config = config;
  setup.tool_definitions = *tools;
  auto start = std::chrono::steady_clock::now();  // set again once the devices are made (as in run)
  const double pace = config.optical.hardware() || config.em.hardware() ? 1.0 : a.speed;
  const auto session_clock = [&start, pace] {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count() * pace;
  };
  auto made = make_run_devices(setup, session_clock, pace, std::numeric_limits<double>::infinity());
  if (!made) return made.error();
  RunDevices& run_devices = *made;
  for (const RunDevice& d : run_devices.devices) fmt::print("device {}\n", d.description);
  start = std::chrono::steady_clock::now();

  std::mutex inbox_mutex;
  std::vector<Sample> inbox;
  std::atomic<bool> feeding{false};
  std::vector<std::unique_ptr<devices::TrackerRunner>> runners;
  for (const RunDevice& d : run_devices.devices) {
    runners.push_back(std::make_unique<devices::TrackerRunner>(*d.tracker, [&](std::span<const Sample> f) {
      if (!feeding.load(std::memory_order_acquire)) return;
      std::lock_guard lock(inbox_mutex);
      for (const Sample& s : f) inbox.push_back(d.to_engine(s));
    }));
    if (auto started = runners.back()->start(); !started) {
      fmt::print(stderr, "error: devices.{}: {}\n", d.role, started.error().message);
      for (auto& r : runners) r->stop();
      return kExitInputError;
    }
  }
  feeding.store(true, std::memory_order_release);
  const double t_begin = session_clock();
  fmt::print("collecting into {}: hold each tool still for a second at a time, all over the working volume, "
             "turning it between holds (Ctrl-C ends)\n",
             dir.string());
  std::fflush(stdout);

  std::optional<StopSignal> stop_signal;
  stop_signal.emplace();
  std::string view = a.view;
  if (view == "auto") view = ::isatty(STDOUT_FILENO) ? "live" : "lines";
  std::vector<Sample> batch, optical_batch, em_batch;
  std::size_t optical_count = 0, em_count = 0;
  // The samples the devices delivered since the last call: into the collector and the files
  // (false when a write failed).
  const auto drain = [&] {
    {
      std::lock_guard lock(inbox_mutex);
      batch.swap(inbox);
    }
    optical_batch.clear();
    em_batch.clear();
    for (Sample& s : batch) {
      collector->push(s);
      s.time.device_s = s.time.host_s;  // the files hold the session clock, shared by both devices
      (s.source == Source::Em ? em_batch : optical_batch).push_back(s);
    }
    batch.clear();
    optical_count += optical_batch.size();
    em_count += em_batch.size();
    return optical_file.append(optical_batch) && em_file.append(em_batch);
  };
  bool write_failed = false;
  auto next_view = std::chrono::steady_clock::now();
  auto next_flush = next_view;
  std::string why_stopped = "interrupted";
  const auto draw = [&](const session::CollectProgress& p) {
    std::string out;
    if (view == "live") out += "\x1b[H\x1b[J";
    out += fmt::format("t = {:6.1f} s  {} {:3.0f} %  dwells {} of {}, cells {} of {}, rotation {:.0f} of {:.0f} deg{}\n",
                       session_clock() - t_begin, bar(p.share), 100.0 * p.share, p.dwells, a.targets.dwells, p.cells,
                       a.targets.cells, p.rotation_spread_deg, a.targets.rotation_spread_deg,
                       p.holding ? "  [holding]" : "");
    if (view == "live") {
      out += fmt::format("  samples: optical {}, EM {}; jitter (median per axis): EM {:.3f} mm, optical {:.3f} mm\n",
                         optical_count, em_count, p.em_jitter_median_mm, p.optical_jitter_median_mm);
      out += collector->coverage_map();
      if (!p.missing.empty()) out += fmt::format("  still needed: {}\n", p.missing);
    }
    fmt::print("{}", out);
    std::fflush(stdout);
  };
  for (;;) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    if (!drain()) write_failed = true;
    const auto now = std::chrono::steady_clock::now();
    if (now >= next_flush) {
      if (!optical_file.flush() || !em_file.flush()) write_failed = true;
      next_flush = now + std::chrono::milliseconds(500);
    }
    const session::CollectProgress p = collector->progress();
    if (view != "none" && now >= next_view) {
      draw(p);
      next_view = now + std::chrono::milliseconds(view == "live" ? 250 : 1000);
    }
    if (write_failed) {
      why_stopped = "writing the sample files failed";
      break;
    }
    if (stop_signal->requested()) break;
    if (p.done()) {
      why_stopped = "every target met";
      break;
    }
    if (a.duration_s && session_clock() - t_begin >= *a.duration_s) {
      why_stopped = "--duration reached";
      break;
    }
    if (run_devices.replay_end_s > 0.0 && !run_devices.hardware && session_clock() - t_begin > run_devices.replay_end_s + 0.5) {
      why_stopped = "end of the recordings";
      break;
    }
  }
  for (auto& r : runners) r->stop();
  stop_signal.reset();
  bool files_ok = drain();
  collector->finish();
  files_ok = optical_file.close() && files_ok;
  files_ok = em_file.close() && files_ok;
  const std::vector<session::DwellRecord>& records = collector->records();
  if (auto w = io::write_text_file_atomic(dir / "dwells.csv", session::format_dwell_records(records)); !w) {
    fmt::print(stderr, "error: {}\n", w.error().message);
    files_ok = false;
  }
  const session::CollectProgress p = collector->progress();
  nlohmann::json j;
  j["format"] = "hybridtrack-collection";
  j["version"] = 1;
  j["config"] = std::filesystem::absolute(a.config).string();
  nlohmann::json tool_files = nlohmann::json::array();
  for (const std::string& f : config.tools.files) tool_files.push_back(std::filesystem::absolute(f).string());
  j["tool_files"] = tool_files;
  j["devices"] = {{"optical", {{"kind", session::device_kind(config.optical)},
                               {"latency_s", config.optical.latency_s ? nlohmann::json(*config.optical.latency_s)
                                                                      : nlohmann::json(nullptr)},
                               {"latency_sd_s", config.optical.latency_sd_s
                                                    ? nlohmann::json(*config.optical.latency_sd_s)
                                                    : nlohmann::json(nullptr)}}},
                  {"em", {{"kind", session::device_kind(config.em)},
                          {"latency_s", config.em.latency_s ? nlohmann::json(*config.em.latency_s) : nlohmann::json(nullptr)}}}};
  // What each device said it is (empty where its protocol does not tell).
  for (std::size_t k = 0; k < runners.size(); ++k) {
    const devices::DeviceIdentity& id = runners[k]->identity();
    j["devices"][run_devices.devices[k].role]["model"] = id.model;
    j["devices"][run_devices.devices[k].role]["serial"] = id.serial;
  }
  nlohmann::json devices_json = nlohmann::json::array();
  for (std::size_t k = 0; k < runners.size(); ++k) {
    const devices::TrackerRunnerCounts c = runners[k]->counts();
    devices_json.push_back({{"role", run_devices.devices[k].role},
                            {"description", run_devices.devices[k].description},
                            {"frames", c.frames},
                            {"faults", c.faults},
                            {"reconnects", c.reconnects}});
    fmt::print("  device {}: {} frames, {} faults, {} reconnects\n", run_devices.devices[k].description, c.frames,
               c.faults, c.reconnects);
  }
  j["device_counts"] = devices_json;
  j["samples"] = {{"optical", optical_count}, {"em", em_count}};
  j["duration_s"] = session_clock() - t_begin;
  j["stopped"] = why_stopped;
  j["targets"] = {{"dwells", a.targets.dwells},
                  {"cells", a.targets.cells},
                  {"rotation_spread_deg", a.targets.rotation_spread_deg},
                  {"cell_mm", a.targets.cell_mm}};
  j["progress"] = {{"dwells", p.dwells},
                   {"records", records.size()},
                   {"cells", p.cells},
                   {"rotation_spread_deg", p.rotation_spread_deg},
                   {"em_jitter_median_mm", finite_or_null(p.em_jitter_median_mm)},
                   {"optical_jitter_median_mm", finite_or_null(p.optical_jitter_median_mm)},
                   {"share", p.share},
                   {"missing", p.missing}};
  if (auto w = write_json_file((dir / "collect.json").string(), j); !w) {
    fmt::print(stderr, "error: {}\n", w.error().message);
    files_ok = false;
  }
  fmt::print("\n{} after {:.1f} s: {} dwells ({} sensor records), {} cells, rotation spread {:.0f} deg; {} optical and "
             "{} EM samples in {}\n",
             why_stopped, session_clock() - t_begin, p.dwells, records.size(), p.cells, p.rotation_spread_deg,
             optical_count, em_count, dir.string());
  if (!p.missing.empty()) fmt::print("  still needed: {}\n", p.missing);
  fmt::print("  next: hybridtrack calibrate-session {}\n", dir.string());
  if (!files_ok) {
    fmt::print(stderr, "error: the collection folder {} is incomplete (see above)\n", dir.string());
    return kExitInputError;
  }
  return p.done() ? kExitOk : kExitNotUsable;
}

}  // namespace

void add_collect_command(CLI::App& app, int& exit_code) {
  auto args = std::make_shared<CollectArgs>();
  CLI::App* cmd = app.add_subcommand(
      "collect", "Record EM and optical samples of the configured devices for calibrating them, with a live view");
  cmd->add_option("--config", args->config, "Run configuration with the devices and tools.files (TOML)")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--out", args->out, "Folder for optical.csv, em.csv, dwells.csv and collect.json")->required();
  cmd->add_option("--duration", args->duration_s, "Stop after S seconds")->check(positive_number());
  cmd->add_option("--speed", args->speed, "Real-time factor of replayed devices (hardware: 1)")
      ->check(positive_number());
  cmd->add_option("--target-dwells", args->targets.dwells, "Dwells per tool with EM sensors to collect")
      ->check(CLI::Range(1, 100000));
  cmd->add_option("--target-cells", args->targets.cells, "Cells of the volume that must hold a dwell")
      ->check(CLI::Range(1, 100000));
  cmd->add_option("--target-rotation", args->targets.rotation_spread_deg,
                  "Rotation spread (deg) of each tool's dwells, for hand-eye calibration")
      ->check(CLI::Range(0.0, 180.0));
  cmd->add_option("--cell", args->targets.cell_mm, "Coverage cell edge (mm)")->check(positive_number());
  cmd->add_option("--view", args->view, "Terminal view")->check(CLI::IsMember({"auto", "live", "lines", "none"}));
  cmd->callback([args, &exit_code] { exit_code = run_collect(*args); });
}

}  // namespace hybridtrack::app
