// `hybridtrack detect`: EM distortion detection (paper 2.5 and beyond).
//   --scenario: the experiment in a simulated world, where the truth is known. The scene is
//     simulated up to the first change of its environment (a distorter moves, the table
//     tilts), a calibration is fitted to that run's pairs, and then the whole scene is run
//     again with an independent noise seed, every EM cycle judged by the detectors and by
//     the paper's two-sensor check and compared with the truth (docs/detection.md).
//   --in: the same detectors on a recording of several EM sensors on one rigid body
//     (cmd_detect_recording.cpp).
#include <fmt/core.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <limits>
#include <optional>
#include <string>
#include <unordered_map>
#include <vector>

#include "commands.hpp"
#include "detect_args.hpp"
#include "detect_report.hpp"
#include "hybridtrack/detection/device_quality_detector.hpp"
#include "hybridtrack/experiments/detection_experiment.hpp"
#include "hybridtrack/field/calibration_file.hpp"
#include "hybridtrack/io/csv_table.hpp"
#include "hybridtrack/sim/scenarios.hpp"
#include "hybridtrack/simdevices/em_noise_model.hpp"
#include "hybridtrack/simdevices/environment_change.hpp"
#include "hybridtrack/simdevices/scenario_calibration.hpp"
#include "json_output.hpp"

namespace hybridtrack::app {

namespace {

/// Per EM cycle and body of the calibration run, the largest field-fit residual of the Ok
/// sensors (em.csv): the distortion-free statistic of the device-quality detector.
Result<std::vector<double>> read_quality_statistics(const std::filesystem::path& em_csv,
                                                    const std::vector<experiments::ExperimentBody>& bodies,
                                                    const sim::SimulatedWorld& world) {
  auto table = io::CsvTable::read(em_csv);
  if (!table) return std::unexpected(table.error());
  const auto col = [&](const char* name) { return table->require_column(name); };
  auto c_t = col("t"), c_sensor = col("sensor"), c_status = col("status"), c_quality = col("field_residual");
  for (const auto* c : {&c_t, &c_sensor, &c_status, &c_quality}) {
    if (!*c) return std::unexpected(c->error());
  }
  std::unordered_map<std::string, std::size_t> body_of_sensor;
  for (std::size_t b = 0; b < bodies.size(); ++b) {
    for (const std::size_t i : bodies[b].sensor_index) body_of_sensor[world.em_sensors()[i].name] = b;
  }
  std::vector<double> out;
  std::vector<double> cycle(bodies.size(), -1.0);
  std::string t_cell;
  const auto flush = [&] {
    for (double& v : cycle) {
      if (v >= 0.0) out.push_back(v);
      v = -1.0;
    }
  };
  for (std::size_t row = 0; row < table->row_count(); ++row) {
    if (table->cell(row, *c_t) != t_cell) {
      flush();
      t_cell = table->cell(row, *c_t);
    }
    if (table->cell(row, *c_status) != "OK") continue;
    const auto it = body_of_sensor.find(table->cell(row, *c_sensor));
    if (it == body_of_sensor.end()) continue;
    auto q = table->number(row, *c_quality);
    if (!q) return std::unexpected(q.error());
    if (std::isfinite(*q)) cycle[it->second] = std::max(cycle[it->second], *q);
  }
  flush();
  return out;
}

int run_detect_scenario(const DetectArgs& a) {
  auto scene = sim::load_scenario(a.scenario);
  if (!scene) {
    fmt::print(stderr, "error: {}\n", scene.error().message);
    return kExitInputError;
  }
  if (a.seed) scene->seed = *a.seed;
  const std::string name = scene->name;
  const std::uint64_t seed_calibration = scene->seed;
  const std::uint64_t seed_evaluation = scene->seed + 1;
  sim::Scene evaluation_scene = *scene;
  evaluation_scene.seed = seed_evaluation;
  auto calibration_world = sim::SimulatedWorld::create(*scene);
  if (!calibration_world) {
    fmt::print(stderr, "error: {}: {}\n", a.scenario, calibration_world.error().message);
    return kExitInputError;
  }
  const std::filesystem::path out_dir = a.out_dir;
  std::error_code ec;
  std::filesystem::create_directories(out_dir, ec);
  if (ec) {
    fmt::print(stderr, "error: --out {}: {}\n", a.out_dir, ec.message());
    return kExitInputError;
  }
  const auto start = std::chrono::steady_clock::now();

  // 1. The environment the calibration sees: everything before the first change.
  const double t_change = simdevices::first_environment_change_s(*calibration_world);
  if (a.calibrate_until_s && *a.calibrate_until_s > t_change) {
    fmt::print(stderr,
               "warning: --calibrate-until {} s is after the environment first changes ({:.2f} s): the "
               "calibration sees the changed environment\n",
               *a.calibrate_until_s, t_change);
  }

  experiments::DetectionExperimentOptions options;
  options.detectors = a.detectors;
  options.fixed_threshold_mm = a.threshold_mm;
  options.false_alarm_rate = a.false_alarm_rate;
  options.noise = simdevices::noise_model_of(calibration_world->scene().em);
  options.optical_sigma_mm = a.optical_sigma_mm;
  options.cross_check_smoothing = a.cross_check_smoothing;
  options.t_from_s = a.t_from_s;
  if (a.t_to_s) options.t_to_s = *a.t_to_s;

  // 2. The calibration: given, or fitted to a run of the calibrated environment.
  field::Calibration calibration;
  std::string calibration_source;
  double t_calibrated = std::numeric_limits<double>::quiet_NaN();  // end of the calibration run (s)
  std::optional<double> quality_threshold = a.quality_threshold;
  const std::filesystem::path run_dir = out_dir / "calibration-run";
  if (!a.calibration_path.empty()) {
    auto cal = field::read_calibration_file(a.calibration_path);
    if (!cal) {
      fmt::print(stderr, "error: --calibration: {}\n", cal.error().message);
      return kExitInputError;
    }
    calibration = std::move(*cal);
    calibration_source = a.calibration_path;
  } else {
    simdevices::ScenarioCalibrationOptions co;
    co.calibrate.method = a.method;
    co.calibrate_until_s = a.calibrate_until_s;
    co.run_dir = run_dir;
    auto fitted = simdevices::calibrate_scenario(*scene, co);
    if (!fitted) {
      fmt::print(stderr, "error: {}\n", fitted.error().message);
      return fitted.error().code == ErrorCode::Degenerate ? kExitNotUsable : kExitInputError;
    }
    t_calibrated = fitted->calibrated_until_s;
    calibration = std::move(fitted->calibration);
    calibration_source = (out_dir / "calibration.json").string();
    if (auto w = field::write_calibration_file(out_dir / "calibration.json", calibration); !w) {
      fmt::print(stderr, "error: {}\n", w.error().message);
      return kExitInputError;
    }
  }
  options.calibration_residual_mm = std::isfinite(calibration.fit.cv_p95_mm) ? calibration.fit.cv_p95_mm : 0.0;

  // 3. The evaluation world, and the device-quality threshold learned from the calibration run.
  auto world = sim::SimulatedWorld::create(std::move(evaluation_scene));
  if (!world) {
    fmt::print(stderr, "error: {}: {}\n", a.scenario, world.error().message);
    return kExitInputError;
  }
  const bool want_quality =
      a.detectors.empty() || std::find(a.detectors.begin(), a.detectors.end(), "device-quality") != a.detectors.end();
  double quality_rate = std::numeric_limits<double>::quiet_NaN();
  if (want_quality && !quality_threshold && a.calibration_path.empty()) {
    // Learn at the smallest share any body gives one detector (bodies run up to all five).
    experiments::DetectionExperimentOptions planned = options;
    planned.quality_threshold = 1.0;  // any finite value: only the bodies and their shares are wanted
    auto bodies = experiments::plan_bodies(*world, planned);
    if (!bodies) {
      fmt::print(stderr, "error: {}\n", bodies.error().message);
      return kExitInputError;
    }
    quality_rate = 1.0;
    for (const experiments::ExperimentBody& b : *bodies) quality_rate = std::min(quality_rate, b.false_alarm_share[3]);
    auto values = read_quality_statistics(run_dir / "em.csv", *bodies, *world);
    if (!values) {
      fmt::print(stderr, "error: {}\n", values.error().message);
      return kExitInputError;
    }
    auto learned = detection::DeviceQualityDetector::learn_threshold(*values, quality_rate);
    if (!learned) {
      fmt::print(stderr, "error: device-quality threshold: {}\n", learned.error().message);
      return kExitInputError;
    }
    quality_threshold = *learned;
  } else if (want_quality && !quality_threshold) {
    fmt::print(stderr, "note: device-quality left out: give --quality-threshold with --calibration\n");
  }
  options.quality_threshold = quality_threshold ? *quality_threshold : std::numeric_limits<double>::quiet_NaN();

  // 4. The experiment.
  if (!a.quiet) {
    options.progress = [start](double t, double total) {
      const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
      if (wall < 1.0) return;
      const int percent = static_cast<int>(100.0 * t / total);
      fmt::print(stderr, "\rdetect: [{:<40}] {:3d}% ({:.0f} of {:.0f} s)", std::string(percent * 40 / 100, '#'),
                 percent, t, total);
    };
  }
  auto experiment = experiments::run_detection_experiment(*world, calibration, options);
  if (!a.quiet) fmt::print(stderr, "\n");
  if (!experiment) {
    fmt::print(stderr, "error: {}\n", experiment.error().message);
    return kExitInputError;
  }
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();

  DetectReportContext context;
  context.setup = {
      {"scenario", name},
      {"seed_calibration", seed_calibration},
      {"seed_evaluation", seed_evaluation},
      {"environment_first_changes_s", finite_or_null(t_change)},
      {"calibration",
       {{"file", calibration_source},
        {"method", calibration.method()},
        {"calibrated_until_s", a.calibration_path.empty() ? nlohmann::json(t_calibrated) : nlohmann::json(nullptr)},
        {"cv_rms_mm", calibration.fit.cv_rms_mm},
        {"cv_p95_mm", calibration.fit.cv_p95_mm}}},
      {"thresholds",
       {{"mode", a.threshold_mm > 0.0 ? "fixed" : "noise-model"},
        {"fixed_mm", a.threshold_mm},
        {"false_alarm_rate", a.false_alarm_rate},
        {"noise_sigma_ref_mm", options.noise.sigma_ref_mm},
        {"noise_range_ref_mm", options.noise.range_ref_mm},
        {"optical_sigma_mm", options.optical_sigma_mm},
        {"cross_check_smoothing", options.cross_check_smoothing},
        {"calibration_residual_mm", options.calibration_residual_mm},
        {"quality_threshold", finite_or_null(options.quality_threshold)},
        {"quality_learned_at_rate", finite_or_null(quality_rate)},
        {"paper_threshold_mm", options.paper_threshold_mm}}},
      {"em_period_s", experiment->em_period_s},
      {"optical_period_s", experiment->optical_period_s},
      {"records", experiment->records.size()},
      {"wall_time_s", wall},
      {"version", HYBRIDTRACK_VERSION}};
  auto report = write_detect_report(out_dir, *experiment, context);
  if (!report) {
    fmt::print(stderr, "error: {}\n", report.error().message);
    return kExitInputError;
  }
  fmt::print("{}", detect_report_markdown(*report));
  fmt::print("\nwritten: {} (detections.csv, roc.csv, figures.csv, report.json, report.md{}) in {:.1f} s\n", a.out_dir,
             a.calibration_path.empty() ? ", calibration.json, calibration-run/" : "", wall);
  return kExitOk;
}

}  // namespace

void add_detect_command(CLI::App& app, int& exit_code) {
  auto a = std::make_shared<DetectArgs>();
  CLI::App* cmd = app.add_subcommand("detect",
                                     "EM distortion detection: the paper's two-sensor check (eq. 4) and "
                                     "detectors beyond it, on a simulated scenario or a recording");
  auto* scenario =
      cmd->add_option("--scenario", a->scenario,
                      "Built-in scenario (" + fmt::format("{}", fmt::join(sim::builtin_scenario_names(), ", ")) +
                          ") or a scene file: the experiment against the simulator's truth");
  auto* in = cmd->add_option("--in", a->in_path, "Recording CSV: t,sensor,x,y,z[,qw,qx,qy,qz][,quality] (mm)");
  scenario->excludes(in);
  cmd->add_option("--body", a->body_path, "--in: the body: a tool file (.toml) or a body file (JSON) with the sensors' positions or one pair distance")
      ->needs(in);
  cmd->add_option("--out", a->out_dir, "Output folder (created if missing)")->required();
  cmd->add_option("--detectors", a->detectors,
                  "Comma-separated: pair-distance, shape, optical-cross-check, device-quality, temporal (default: all "
                  "that apply)")
      ->delimiter(',')
      ->check(CLI::IsMember({"pair-distance", "shape", "optical-cross-check", "device-quality", "temporal"}));
  cmd->add_option("--threshold", a->threshold_mm,
                  "Fixed threshold for every mm detector (the paper's rule); default: from the noise model")
      ->check(positive_number());
  cmd->add_option("--false-alarm-rate", a->false_alarm_rate,
                  "Noise-model thresholds: false-alarm rate per body and sample of all detectors together")
      ->check(CLI::Range(1e-9, 0.5));
  cmd->add_option("--quality-threshold", a->quality_threshold,
                  "Device-quality threshold in the device's unit (scenario: learned from the calibration run)")
      ->check(positive_number());
  cmd->add_option("--calibration", a->calibration_path,
                  "Calibration file to correct with (scenario default: fitted to a run before the first change)");
  cmd->add_option("--method", a->method, "Scenario: field model of the fitted calibration")
      ->check(CLI::IsMember({"nearest", "trilinear", "poly", "rbf"}));
  cmd->add_option("--calibrate-until", a->calibrate_until_s,
                  "Scenario: calibration run length in s (default: until the environment first changes)")
      ->check(positive_number());
  cmd->add_option("--seed", a->seed, "Scenario: noise seed of the calibration run (the evaluation uses seed + 1)");
  cmd->add_option("--optical-sigma", a->optical_sigma_mm,
                  "Scenario: per-axis sigma of the optical pose at the sensors, mm (cross-check)")
      ->check(positive_number());
  cmd->add_option("--cross-check-smoothing", a->cross_check_smoothing,
                  "Scenario: weight of the cross-check's smoothed part in (0, 1]; 1 switches it off")
      ->check(CLI::Range(1e-3, 1.0));
  cmd->add_option("--from", a->t_from_s, "Scenario: evaluate from this time (s)")->check(non_negative_number());
  cmd->add_option("--to", a->t_to_s, "Scenario: evaluate up to this time (s)")->check(positive_number());
  cmd->add_option("--noise-rms", a->noise_rms_mm, "--in: the device's RMS 3-D position jitter at --noise-range, mm")
      ->check(positive_number());
  cmd->add_option("--noise-range", a->noise_range_mm, "--in: range of --noise-rms, mm")->check(positive_number());
  cmd->add_flag("--quiet", a->quiet, "No progress bar");
  cmd->callback([a, &exit_code] {
    if (a->scenario.empty() == a->in_path.empty()) {
      fmt::print(stderr, "error: detect needs exactly one of --scenario and --in\n");
      exit_code = kExitUsage;
      return;
    }
    if (!a->in_path.empty()) {
      if (a->body_path.empty()) {
        fmt::print(stderr, "error: --in needs --body\n");
        exit_code = kExitUsage;
        return;
      }
      exit_code = run_detect_recording(*a);
      return;
    }
    exit_code = run_detect_scenario(*a);
  });
}

}  // namespace hybridtrack::app
