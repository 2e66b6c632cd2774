// `hybridtrack calibrate-session DIR`: makes the tool files and the calibration file of the
// user's devices from a folder `hybridtrack collect` wrote, chaining the existing steps:
//   1. hand-eye calibration (AX = YB) per EM sensor over its dwells: T_tool_sensor;
//   2. calibration pairs (the sensor's EM reading beside T_opt_tool T_tool_sensor), the
//      registration of the EM frame into the optical frame (paper eq. 1) and the static field
//      model (eqs. 2-3) with its cross-validated error (`field::calibrate`);
//   3. where the calibration is weak: each coverage cell held out in turn and predicted by a
//      calibration made without it;
//   4. the EM jitter law from the dwells' spread (`field::fit_em_jitter_law`), the optical
//      jitter, and the EM latency against the optical by temporal calibration of the motion
//      between dwells (`registration::align_clocks`, with its uncertainty).
// It writes DIR/calibration-report.json and, only when every step is usable, the calibration
// file (DIR/calibration.json), the measured tool files (DIR/tools/) and DIR/run.toml: the
// collection's configuration pointing at them, which `hybridtrack run --config` takes as it is.
#include <fmt/core.h>
#include <toml++/toml.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <ctime>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "commands.hpp"
#include "hybridtrack/core/numbers.hpp"
#include "hybridtrack/core/statistics.hpp"
#include "hybridtrack/field/calibrate.hpp"
#include "hybridtrack/field/calibration_file.hpp"
#include "hybridtrack/field/jitter_law_fit.hpp"
#include "hybridtrack/io/device_csv.hpp"
#include "hybridtrack/io/text_file.hpp"
#include "hybridtrack/io/tool_file.hpp"
#include "hybridtrack/registration/clock_alignment.hpp"
#include "hybridtrack/session/calibration_steps.hpp"
#include "hybridtrack/session/device_session.hpp"
#include "hybridtrack/session/dwell_records_csv.hpp"
#include "hybridtrack/session/receive_jitter.hpp"
#include "derived_config.hpp"
#include "json_output.hpp"

namespace hybridtrack::app {
namespace {

struct CalibrateSessionArgs {
  std::string dir;
  std::string method = "poly";
  double cell_mm = 50.0;
  bool robust = false;
};

std::string utc_now() {
  const std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

/// DIR/run.toml: the collection's configuration with tools.files and calibration.file
/// pointing at what this command wrote (paths relative to DIR).
Result<void> write_session_config(const std::string& config_path, const std::filesystem::path& dir,
                                  toml::array tool_files) {
  if (config_path.empty()) return fail(ErrorCode::NotFound, "collect.json names no configuration");
  return write_derived_config(
      config_path, dir / "run.toml",
      fmt::format("Written by hybridtrack calibrate-session from {}: the same devices, with the tool files and the "
                  "calibration it measured (paths relative to this file).",
                  config_path),
      [&tool_files](toml::table& root) {
        if (!root["tools"].is_table()) root.insert("tools", toml::table{});
        root["tools"].as_table()->insert_or_assign("files", std::move(tool_files));
        if (!root["calibration"].is_table()) root.insert("calibration", toml::table{});
        root["calibration"].as_table()->insert_or_assign("file", "calibration.json");
      });
}

int fail_with(const std::string& what) {
  fmt::print(stderr, "error: {}\n", what);
  return kExitInputError;
}

int run_calibrate_session(const CalibrateSessionArgs& a) {
  const std::filesystem::path dir(a.dir);
  // --- the collection --------------------------------------------------------------------
  auto meta_text = io::read_text_file(dir / "collect.json");
  if (!meta_text) return fail_with(fmt::format("{} (is {} a folder `hybridtrack collect` wrote?)", meta_text.error().message, dir.string()));
  const nlohmann::json meta = nlohmann::json::parse(*meta_text, nullptr, false);
  if (!meta.is_object() || meta.value("format", "") != "hybridtrack-collection" || !meta.contains("tool_files") ||
      !meta["tool_files"].is_array() || !meta.contains("devices")) {
    return fail_with(fmt::format("{}: not a collection summary (format hybridtrack-collection, with tool_files and "
                                 "devices)",
                                 (dir / "collect.json").string()));
  }
  std::vector<std::string> tool_paths;
  for (const nlohmann::json& f : meta["tool_files"]) {
    if (!f.is_string()) return fail_with(fmt::format("{}: tool_files: expected paths", (dir / "collect.json").string()));
    tool_paths.push_back(f.get<std::string>());
  }
  auto tools = session::read_tool_files(tool_paths);
  if (!tools) return fail_with(tools.error().message);
  auto records = session::read_dwell_records(dir / "dwells.csv");
  if (!records) return fail_with(records.error().message);
  const std::string em_kind = meta["devices"]["em"].value("kind", "");
  const std::string optical_kind = meta["devices"]["optical"].value("kind", "");
  const nlohmann::json& optical_latency_json = meta["devices"]["optical"]["latency_s"];
  const double optical_latency_s = optical_latency_json.is_number() ? optical_latency_json.get<double>() : 0.0;
  const nlohmann::json optical_latency_sd_json = meta["devices"]["optical"].value("latency_sd_s", nlohmann::json());
  const double optical_latency_sd_s = optical_latency_sd_json.is_number() && optical_latency_sd_json.get<double>() >= 0.0
                                          ? optical_latency_sd_json.get<double>()
                                          : std::numeric_limits<double>::quiet_NaN();
  fmt::print("calibrate-session {}: {} dwell records of {} tools ({} EM, {} optical)\n", dir.string(), records->size(),
             tools->size(), em_kind, optical_kind);

  bool usable = true;
  std::vector<std::string> problems;
  nlohmann::json report;
  report["collection"] = dir.string();

  // --- 1. hand-eye per sensor --------------------------------------------------------------
  fmt::print("1. hand-eye calibration (AX = YB) per EM sensor:\n");
  const session::ToolSensorCalibration sensors =
      session::calibrate_tool_sensors(*tools, *records, fmt::format("calibrate-session {} ({})", dir.string(), utc_now()));
  problems = sensors.problems;
  const std::vector<ToolDefinition>& measured = sensors.tools;
  const std::vector<std::string>& calibrated_tools = sensors.calibrated_tools;
  nlohmann::json handeye_json = nlohmann::json::array();
  for (const session::SensorHandEye& he : sensors.sensors) {
    fmt::print("   {}/{}: {} dwells, {} rejected, position residual RMS {:.3f} mm (max {:.3f}), rotation {:.3f} deg "
               "median, rotation spread {:.0f} deg{}\n",
               he.tool, he.sensor, he.dwells, he.rejected, he.position_residual_rms_mm, he.position_residual_max_mm,
               he.rotation_residual_median_deg, he.rotation_spread_deg,
               he.usable ? "" : fmt::format(": NOT USABLE ({})", he.degeneracy));
    handeye_json.push_back({{"tool", he.tool},
                            {"sensor", he.sensor},
                            {"dwells", he.dwells},
                            {"rejected", he.rejected},
                            {"position_residual_rms_mm", finite_or_null(he.position_residual_rms_mm)},
                            {"position_residual_max_mm", finite_or_null(he.position_residual_max_mm)},
                            {"rotation_residual_median_deg", finite_or_null(he.rotation_residual_median_deg)},
                            {"rotation_spread_deg", he.rotation_spread_deg},
                            {"usable", he.usable},
                            {"degeneracy", he.degeneracy}});
  }
  report["handeye"] = handeye_json;
  if (calibrated_tools.empty()) {
    for (const std::string& p : problems) fmt::print(stderr, "  {}\n", p);
    return fail_with("no tool could be calibrated (see above); collect more dwells, turning the tools more");
  }

  // --- 2. pairs, registration and field model ------------------------------------------------
  std::vector<std::size_t> pair_record;
  const io::CalibrationPairs pairs = session::dwell_calibration_pairs(*records, sensors, &pair_record);
  field::CalibrateOptions options;
  options.method = a.method;
  options.robust = a.robust;
  options.cv_block_mm = a.cell_mm;
  // A hand-held collection is sparse: the support follows the cells that hold dwells.
  options.support_cell_mm = a.cell_mm;
  options.local_error.cell_mm = options.local_error.radius_mm = a.cell_mm;
  auto fitted = field::calibrate(pairs, options);
  if (!fitted) return fail_with(fmt::format("calibration: {}", fitted.error().message));
  field::Calibration c = fitted->calibration;
  fmt::print("2. registration (eq. 1) of {} pairs: FRE RMS {:.3f} mm, max {:.3f} mm, {} rejected; field model {} "
             "({}): CV RMS {:.3f} mm, p95 {:.3f} mm, max {:.3f} mm over {}-mm blocks, coverage {:.0f} %{}\n",
             pairs.size(), c.registration.fre_rms_mm, c.registration.fre_max_mm, c.registration.rejected.size(),
             c.method(), c.fit.parameters, c.fit.cv_rms_mm, c.fit.cv_p95_mm, c.fit.cv_max_mm, a.cell_mm,
             100.0 * c.fit.coverage, fitted->usable() ? "" : fmt::format(": NOT USABLE ({})", fitted->degeneracy()));
  if (!fitted->usable()) {
    usable = false;
    problems.push_back("calibration: " + fitted->degeneracy());
  }
  report["registration"] = {{"pairs", pairs.size()},
                            {"fre_rms_mm", finite_or_null(c.registration.fre_rms_mm)},
                            {"fre_max_mm", finite_or_null(c.registration.fre_max_mm)},
                            {"rejected", c.registration.rejected.size()}};
  report["fit"] = {{"method", std::string(c.method())},
                   {"parameters", c.fit.parameters},
                   {"cv_rms_mm", finite_or_null(c.fit.cv_rms_mm)},
                   {"cv_p95_mm", finite_or_null(c.fit.cv_p95_mm)},
                   {"cv_max_mm", finite_or_null(c.fit.cv_max_mm)},
                   {"coverage", finite_or_null(c.fit.coverage)},
                   {"usable", fitted->usable()}};

  // --- 3. where it is weak: every cell held out in turn --------------------------------------
  const std::vector<session::CellCheck> cells =
      fitted->usable() ? session::held_out_cells(pairs, options, a.cell_mm) : std::vector<session::CellCheck>{};
  std::size_t edge = 0;
  for (const session::CellCheck& k : cells) edge += k.predicted == 0 ? 1 : 0;
  fmt::print("3. each of {} cells ({:.0f} mm) held out and predicted by a calibration made without it ({} at the edge "
             "of the others' support, not predicted); the weakest:\n",
             cells.size(), a.cell_mm, edge);
  nlohmann::json cells_json = nlohmann::json::array();
  for (std::size_t k = 0; k < cells.size(); ++k) {
    const session::CellCheck& ck = cells[k];
    const Eigen::Vector3d& centre = ck.centre_mm;
    if (k < 5 && ck.predicted > 0) {
      fmt::print("   cell at ({:.0f}, {:.0f}, {:.0f}) mm (optical frame): {} pairs, held-out error mean {:.2f} mm, max "
                 "{:.2f} mm{}\n",
                 centre.x(), centre.y(), centre.z(), ck.pairs, ck.mean_mm, ck.max_mm,
                 ck.max_mm > 2.0 ? "  <- weak: collect more here" : "");
    }
    cells_json.push_back({{"centre_mm", {centre.x(), centre.y(), centre.z()}},
                          {"pairs", ck.pairs},
                          {"predicted", ck.predicted},
                          {"held_out_mean_mm", finite_or_null(ck.mean_mm)},
                          {"held_out_max_mm", finite_or_null(ck.max_mm)}});
  }
  report["cells"] = cells_json;

  // --- 4. device figures ----------------------------------------------------------------------
  std::vector<double> range, em_sd, rot_sd, opt_sd;
  for (const std::size_t i : pair_record) {
    const session::DwellRecord& r = (*records)[i];
    range.push_back(r.range_mm);
    // Hand tremor moves the marker too: the optical spread is taken out in quadrature.
    em_sd.push_back(std::sqrt(std::max(0.0, r.em_sd_mm * r.em_sd_mm - r.optical_sd_mm * r.optical_sd_mm)));
    rot_sd.push_back(r.em_rotation_sd_deg);
    opt_sd.push_back(r.optical_sd_mm);
  }
  auto jitter = field::fit_em_jitter_law(range, em_sd, rot_sd);
  if (!jitter) return fail_with(jitter.error().message);
  if (!jitter->usable()) {
    usable = false;
    problems.push_back("EM jitter: fewer than two dwells with a measurable spread");
  }
  const field::EmJitterLaw& law = jitter->law;
  fmt::print("4. EM jitter {:.3f} mm per axis at {:.0f} mm, growing as r^{:.2f} ({}; {} dwells, ranges {:.0f}-{:.0f} mm, "
             "log residual sd {:.2f}); orientation {:.3f} deg at {:.0f} mm\n",
             law.sigma_ref_mm, law.range_ref_mm, law.exponent,
             jitter->exponent_fitted ? "exponent fitted" : "exponent assumed: too narrow a range", jitter->dwells,
             jitter->range_min_mm, jitter->range_max_mm, jitter->log_residual_sd, law.orientation_sigma_ref_deg,
             law.range_ref_mm);

  field::DeviceFigures em;
  em.kind = em_kind;
  em.model = meta["devices"]["em"].value("model", "");
  em.serial = meta["devices"]["em"].value("serial", "");
  em.em_jitter = law;
  em.jitter_mm = field::DeviceFigure{summarize(em_sd).median, std::numeric_limits<double>::quiet_NaN(), true, em_sd.size()};
  field::DeviceFigures optical;
  optical.kind = optical_kind;
  optical.model = meta["devices"]["optical"].value("model", "");
  optical.serial = meta["devices"]["optical"].value("serial", "");
  optical.jitter_mm = field::DeviceFigure{summarize(opt_sd).median, std::numeric_limits<double>::quiet_NaN(), true,
                                          opt_sd.size()};
  optical.latency_s = field::DeviceFigure{optical_latency_s, optical_latency_sd_s, optical_latency_json.is_number(), 0};

  // EM latency against the optical: the motion between dwells of the sensor that moved most.
  auto optical_samples = io::read_device_csv(dir / "optical.csv", {0, Source::Optical});
  auto em_samples = io::read_device_csv(dir / "em.csv", {1, Source::Em});
  session::LatencyBetweenDwells latency;
  if (optical_samples && em_samples) {
    latency = session::em_latency_between_dwells(*optical_samples, *em_samples, sensors);
  } else {
    latency.why_not = !optical_samples ? optical_samples.error().message : em_samples.error().message;
  }
  if (optical_samples && em_samples) {
    optical.receive_jitter_s = session::receive_jitter_s(*optical_samples);
    em.receive_jitter_s = session::receive_jitter_s(*em_samples);
  }
  const std::optional<registration::ClockAlignmentReport>& best = latency.best;
  if (best) {
    em.latency_s = field::DeviceFigure{optical_latency_s + best->offset_s, best->uncertainty_s, true,
                                       best->segments_used};
    fmt::print("   EM latency {:.1f} ms = optical {:.1f} ms ({}) + {:.1f} ms by temporal calibration (sd {:.2f} ms over "
               "{} segments, correlation {:.3f})\n",
               1000.0 * em.latency_s.value, 1000.0 * optical_latency_s,
               optical_latency_json.is_number() ? "configured" : "assumed", 1000.0 * best->offset_s,
               1000.0 * best->uncertainty_s, best->segments_used, best->correlation);
  } else {
    em.latency_s = field::DeviceFigure{optical_latency_s, std::numeric_limits<double>::quiet_NaN(), false, 0};
    fmt::print("   EM latency: not measured ({}); assumed equal to the optical\n", latency.why_not);
  }
  fmt::print("   optical jitter {:.3f} mm per axis (median of {} dwells)\n", optical.jitter_mm.value, opt_sd.size());
  fmt::print("   receive jitter {:.2f} ms optical, {:.2f} ms EM (sd, from the frame intervals; nan: too few frames)\n",
             1000.0 * optical.receive_jitter_s.value, 1000.0 * em.receive_jitter_s.value);
  report["em_jitter"] = {{"sigma_ref_mm", law.sigma_ref_mm},      {"range_ref_mm", law.range_ref_mm},
                         {"exponent", law.exponent},              {"exponent_fitted", jitter->exponent_fitted},
                         {"dwells", jitter->dwells},              {"log_residual_sd", jitter->log_residual_sd},
                         {"orientation_sigma_ref_deg", law.orientation_sigma_ref_deg}};
  report["em_latency_s"] = {{"value", em.latency_s.value},
                            {"sd", finite_or_null(em.latency_s.sd)},
                            {"measured", em.latency_s.measured}};
  report["optical_jitter_mm"] = optical.jitter_mm.value;
  report["receive_jitter_s"] = {{"optical", finite_or_null(optical.receive_jitter_s.value)},
                                {"em", finite_or_null(em.receive_jitter_s.value)}};

  c.em_device = em_kind;
  c.optical_device = optical_kind;
  c.em_figures = em;
  c.optical_figures = optical;
  c.tools = calibrated_tools;
  c.created_utc = utc_now();
  c.source = dir.string();
  c.sensor_offsets.clear();
  for (const auto& [name, X] : sensors.T_tool_sensor) c.sensor_offsets.push_back(field::SensorOffset{name, X, "hand-eye", kNaN});

  for (const std::string& p : problems) fmt::print(stderr, "  problem: {}\n", p);
  report["problems"] = problems;
  report["usable"] = usable;
  (void)write_json_file((dir / "calibration-report.json").string(), report);
  if (!usable) {
    fmt::print(stderr, "error: the calibration is not usable (above); nothing written but {}\n",
               (dir / "calibration-report.json").string());
    return kExitNotUsable;
  }
  const std::filesystem::path out = dir / "calibration.json";
  if (auto w = field::write_calibration_file(out, c); !w) return fail_with(w.error().message);
  fmt::print("calibration file: {}\n", out.string());
  std::error_code ec;
  std::filesystem::create_directories(dir / "tools", ec);
  if (ec) return fail_with(fmt::format("cannot create {}: {}", (dir / "tools").string(), ec.message()));
  toml::array tool_files;
  for (std::size_t k = 0; k < measured.size(); ++k) {
    const std::filesystem::path name = std::filesystem::path("tools") / std::filesystem::path(tool_paths[k]).filename();
    tool_files.push_back(name.string());
    if (auto w = io::write_tool_file(dir / name, measured[k]); !w) return fail_with(w.error().message);
    fmt::print("tool file: {}{}\n", (dir / name).string(),
               std::find(calibrated_tools.begin(), calibrated_tools.end(), measured[k].name) != calibrated_tools.end()
                   ? fmt::format(" (T_tool_sensor of {} sensors measured)", measured[k].sensors.size())
                   : " (as given: not calibrated)");
  }
  if (auto w = write_session_config(meta.value("config", ""), dir, std::move(tool_files)); !w) {
    return fail_with(w.error().message);
  }
  fmt::print("run configuration: {} (next: hybridtrack run --config {})\n", (dir / "run.toml").string(),
             (dir / "run.toml").string());
  return problems.empty() ? kExitOk : kExitNotUsable;
}

}  // namespace

void add_calibrate_session_command(CLI::App& app, int& exit_code) {
  auto args = std::make_shared<CalibrateSessionArgs>();
  CLI::App* cmd = app.add_subcommand(
      "calibrate-session",
      "Make the tool files and the calibration file of the user's devices from a `collect` folder");
  cmd->add_option("dir", args->dir, "Folder written by `hybridtrack collect`")->required()->check(CLI::ExistingDirectory);
  cmd->add_option("--method", args->method, "Field model")->check(CLI::IsMember({"poly", "rbf"}));
  cmd->add_option("--cell", args->cell_mm, "Cell (mm) of the cross-validation blocks, the support and the weak-cell check")
      ->check(positive_number());
  cmd->add_flag("--robust", args->robust, "Robust registration (rejected pairs left out of the fit)");
  cmd->callback([args, &exit_code] { exit_code = run_calibrate_session(*args); });
}

}  // namespace hybridtrack::app
