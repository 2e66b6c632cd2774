#include "hybridtrack/session/device_session.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <utility>

#include "hybridtrack/field/calibration_file.hpp"
#include "hybridtrack/fusion/engine_defaults.hpp"
#include "hybridtrack/io/tool_file.hpp"

namespace hybridtrack::session {
namespace {

/// How the calibration of these devices is made, for the refusals.
constexpr const char* kHowToCalibrate =
    "make it with `hybridtrack collect --config FILE --out DIR` and `hybridtrack calibrate-session DIR --out "
    "calibration.json` (README: real trackers)";

std::string figure_text(const field::DeviceFigure& f, double scale, const char* unit, bool configured) {
  if (configured) return "configured";
  if (!f.measured) return "assumed";
  std::string s = fmt::format("measured over {} samples", f.samples);
  if (std::isfinite(f.sd)) s += fmt::format(", sd {:.2f} {}", f.sd * scale, unit);
  return s;
}

/// "0.42 ms" for a measured receive jitter, "not measured" without one.
std::string jitter_text(const field::DeviceFigure& f) {
  return f.measured && std::isfinite(f.value) ? fmt::format("{:.2f} ms", 1000.0 * f.value) : "not measured";
}

/// The calibration's figures of one device, checked against its configuration.
Result<const field::DeviceFigures*> figures_for(const field::Calibration& c, const DeviceConfig& device, bool em,
                                                const std::string& file) {
  const char* role = em ? "EM" : "optical";
  const std::optional<field::DeviceFigures>& f = em ? c.em_figures : c.optical_figures;
  const std::string named = em ? c.em_device : c.optical_device;
  if (!f) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("calibration.file {}: made for {} device '{}' and holds no device figures (a simulated "
                            "room's, or version 1): {}",
                            file, role, named, kHowToCalibrate));
  }
  const std::string kind = device_kind(device);
  if (f->kind.rfind("sim", 0) == 0) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("calibration.file {}: made for the simulated {} device '{}', not for devices.{}.driver "
                            "\"{}\": {}",
                            file, role, f->kind, em ? "em" : "optical", device.driver, kHowToCalibrate));
  }
  // A replayed recording may be calibrated by a live session of the devices it recorded.
  if (kind != "replay" && f->kind != kind) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("calibration.file {}: made with {} device kind '{}', but devices.{}.driver is \"{}\": {}",
                            file, role, f->kind, em ? "em" : "optical", device.driver, kHowToCalibrate));
  }
  return &*f;
}

}  // namespace

std::string device_kind(const DeviceConfig& device) { return device.driver; }

Result<std::optional<std::size_t>> reference_tool_index(const FusionConfig& fusion,
                                                       const std::vector<ToolDefinition>& tools) {
  if (fusion.reference == "optical") return std::optional<std::size_t>{};
  std::size_t r = 0;
  while (r < tools.size() && tools[r].name != fusion.reference) ++r;
  if (r == tools.size()) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("fusion.reference: '{}' is not a tracked tool (use \"optical\" or a tool name)",
                            fusion.reference));
  }
  if (!tools[r].has_optical()) {
    return fail(ErrorCode::InvalidArgument, fmt::format("fusion.reference: '{}' has no optical marker", fusion.reference));
  }
  return std::optional<std::size_t>{r};
}

Result<std::vector<ToolDefinition>> read_tool_files(const std::vector<std::string>& paths) {
  std::vector<ToolDefinition> tools;
  for (const std::string& path : paths) {
    auto tool = io::read_tool_file(path);
    if (!tool) return std::unexpected(tool.error().with_context("tools.files"));
    tools.push_back(std::move(*tool));
  }
  if (auto v = validate_tool_set(tools); !v) return std::unexpected(v.error().with_context("tools.files"));
  return tools;
}

Result<DeviceSession> prepare_device_session(const RunConfig& config, fusion::FusionMode mode) {
  if (config.tools.files.empty()) {
    return fail(ErrorCode::InvalidArgument,
                "tools.files: a run on fob, ndi or replay devices needs a tool file per tool (its channels and "
                "sensor offsets; docs/file-formats.md, configs/tools/): write them, then measure them with "
                "`hybridtrack collect` and `hybridtrack calibrate-session`");
  }
  if (config.calibration.file.empty()) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("calibration.file: a run on fob, ndi or replay devices needs a calibration made with "
                            "them, never one fitted to a simulated room: {}",
                            kHowToCalibrate));
  }
  if (config.fusion.calibrate_latency) {
    return fail(ErrorCode::InvalidArgument,
                "fusion.calibrate_latency: only for simulated devices; with real devices the EM latency comes from "
                "the calibration file (measured by `hybridtrack calibrate-session`) or devices.em.latency_s");
  }
  DeviceSession s;
  auto tools = read_tool_files(config.tools.files);
  if (!tools) return std::unexpected(tools.error());
  s.tools = std::move(*tools);
  auto calibration = field::read_calibration_file(config.calibration.file);
  if (!calibration) return std::unexpected(calibration.error().with_context("calibration.file"));
  s.calibration = std::move(*calibration);
  const std::string& file = config.calibration.file;

  if (!s.calibration.model) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("calibration.file {}: holds a registration only, no field model: real devices are "
                            "never run uncorrected; {}",
                            file, kHowToCalibrate));
  }
  auto em = figures_for(s.calibration, config.em, true, file);
  if (!em) return std::unexpected(em.error());
  auto optical = figures_for(s.calibration, config.optical, false, file);
  if (!optical) return std::unexpected(optical.error());
  for (std::size_t k = 0; k < s.tools.size(); ++k) {
    const ToolDefinition& tool = s.tools[k];
    if (!tool.has_em()) continue;
    const auto& made_for = s.calibration.tools;
    if (std::find(made_for.begin(), made_for.end(), tool.name) == made_for.end()) {
      std::string names;
      for (const std::string& n : made_for) names += (names.empty() ? "" : ", ") + n;
      return fail(ErrorCode::InvalidArgument,
                  fmt::format("calibration.file {}: made for the tools {}, not for '{}' ({}): {}", file,
                              names.empty() ? "(none recorded)" : names, tool.name, config.tools.files[k],
                              kHowToCalibrate));
    }
    for (const ToolSensor& sensor : tool.sensors) {
      if (!sensor.measured) {
        return fail(ErrorCode::InvalidArgument,
                    fmt::format("tools.files {}: sensor '{}' of '{}' has no measured T_tool_sensor: {}",
                                config.tools.files[k], sensor.name, tool.name, kHowToCalibrate));
      }
    }
  }

  const field::EmJitterLaw& law = (*em)->em_jitter;
  s.options =
      fusion::default_engine_options(mode, fusion::noise_model_of(law), s.calibration, config.optical.latency_sd_s);
  const field::DeviceFigure& em_latency = (*em)->latency_s;
  const field::DeviceFigure& optical_latency = (*optical)->latency_s;
  s.options.optical_latency_s = config.optical.latency_s
                                    ? *config.optical.latency_s
                                    : (std::isfinite(optical_latency.value) ? optical_latency.value : 0.0);
  s.options.em_latency_s =
      config.em.latency_s ? *config.em.latency_s : (std::isfinite(em_latency.value) ? em_latency.value : 0.0);
  // Temporal calibration measures the EM latency against the optical one; an EM tracker that
  // is faster than the assumed optical latency shifts both (only their difference is known).
  if (s.options.em_latency_s < 0.0 && !config.em.latency_s && !config.optical.latency_s) {
    s.options.optical_latency_s -= s.options.em_latency_s;
    s.options.em_latency_s = 0.0;
  } else if (s.options.em_latency_s < 0.0) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("devices: the EM latency comes out {:.2f} ms (before the configured optical latency): set "
                            "devices.em.latency_s",
                            1000.0 * s.options.em_latency_s));
  }

  const field::Calibration& c = s.calibration;
  s.figures.push_back(fmt::format(
      "calibration {} ({} model, made {}): registration FRE {:.2f} mm, field CV RMS {:.2f} mm, p95 {:.2f} mm; {}", file,
      c.method(), c.created_utc, c.registration.fre_rms_mm, c.fit.cv_rms_mm, c.fit.cv_p95_mm,
      c.local_error.empty()
          ? std::string("no local error map: the p95 is the allowance of EM without an online bias everywhere")
          : fmt::format("local error {:.2f}-{:.2f} mm over {} cells of {:g} mm (EM's allowance where the tool is)",
                        c.local_error.min_mm(),
                        c.local_error.max_mm(), c.local_error.error_mm.size(), c.local_error.cell_mm)));
  s.figures.push_back(fmt::format("optical latency {:.1f} ms ({}{})", 1000.0 * s.options.optical_latency_s,
                                  figure_text(optical_latency, 1000.0, "ms", config.optical.latency_s.has_value()),
                                  optical_latency.measured || config.optical.latency_s
                                      ? ""
                                      : ": an optical tracker's own latency cannot be measured from its data; set "
                                        "devices.optical.latency_s"));
  s.figures.push_back(fmt::format("EM latency {:.1f} ms ({})", 1000.0 * s.options.em_latency_s,
                                  figure_text(em_latency, 1000.0, "ms", config.em.latency_s.has_value())));
  const double optical_sd = config.optical.latency_sd_s.value_or(optical_latency.sd);
  s.figures.push_back(fmt::format(
      "clock bound {:.1f} ms (99.9 %; a tool at 100 mm/s adds {:.2f} mm): optical latency sd {}, receive jitter "
      "{} optical, {} EM",
      1000.0 * s.options.fusion.time_bound_s, 100.0 * s.options.fusion.time_bound_s,
      std::isfinite(optical_sd) ? fmt::format("{:.1f} ms ({})", 1000.0 * optical_sd,
                                              config.optical.latency_sd_s ? "configured" : "from the calibration")
                                : fmt::format("{:.1f} ms (assumed: set devices.optical.latency_sd_s)",
                                              1000.0 * fusion::kAssumedLatencySdS),
      jitter_text((*optical)->receive_jitter_s), jitter_text((*em)->receive_jitter_s)));
  s.figures.push_back(fmt::format("EM jitter {:.3f} mm per axis at {:.0f} mm, growing as r^{:.1f} ({})",
                                  law.sigma_ref_mm, law.range_ref_mm, law.exponent,
                                  law.measured ? fmt::format("measured over {} dwells", law.dwells) : "assumed"));
  const field::DeviceFigure& jitter = (*optical)->jitter_mm;
  s.figures.push_back(fmt::format("optical jitter {} ({})",
                                  std::isfinite(jitter.value) ? fmt::format("{:.3f} mm per axis", jitter.value) : "-",
                                  figure_text(jitter, 1.0, "mm", false)));
  if (!config.optical.error_mm && jitter.measured && std::isfinite(jitter.value)) {
    s.optical_error_mm = std::sqrt(3.0) * jitter.value;  // per-axis sd -> 3-D RMS; the driver keeps its figure if larger
  }

  auto reference = reference_tool_index(config.fusion, s.tools);
  if (!reference) return std::unexpected(reference.error());
  s.options.reference_tool = *reference;
  return s;
}

Result<void> check_device_identity(std::string_view role, std::string_view model, std::string_view serial,
                                   const field::Calibration& calibration, std::string_view calibration_file) {
  const std::optional<field::DeviceFigures>& f = role == "em" ? calibration.em_figures : calibration.optical_figures;
  if (!f || f->serial.empty() || f->serial == serial) return {};
  const std::string made_with =
      f->model.empty() ? fmt::format("serial {}", f->serial) : fmt::format("{} serial {}", f->model, f->serial);
  if (serial.empty()) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("devices.{}: the connected device{} reports no serial number, but calibration.file {} "
                            "was made with {}: {}",
                            role, model.empty() ? "" : fmt::format(" ({})", model), calibration_file, made_with,
                            kHowToCalibrate));
  }
  return fail(ErrorCode::InvalidArgument,
              fmt::format("devices.{}: the connected device{} is serial {}, but calibration.file {} was made with "
                          "{}: {}",
                          role, model.empty() ? "" : fmt::format(" ({})", model), serial, calibration_file, made_with,
                          kHowToCalibrate));
}

}  // namespace hybridtrack::session
