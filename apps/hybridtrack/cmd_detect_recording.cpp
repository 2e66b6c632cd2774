// `hybridtrack detect --in FILE.csv --body BODY.json --out DIR`: the distortion detectors on
// a recording of several EM sensors on one rigid body, made elsewhere (docs/detection.md).
// Output: detections.csv (one row per time) and summary.json.
#include <fmt/core.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <filesystem>
#include <cmath>
#include <iterator>
#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "commands.hpp"
#include "detect_args.hpp"
#include "hybridtrack/detection/body_snapshot.hpp"
#include "hybridtrack/detection/detector_set.hpp"
#include "hybridtrack/field/calibration_file.hpp"
#include "hybridtrack/field/em_corrector.hpp"
#include "hybridtrack/fusion/em_input.hpp"
#include "hybridtrack/io/body_file.hpp"
#include "hybridtrack/io/tool_file.hpp"
#include "hybridtrack/io/sensor_recording_csv.hpp"
#include "hybridtrack/io/text_file.hpp"
#include "json_output.hpp"

namespace hybridtrack::app {
namespace {

bool wanted(const DetectArgs& a, std::string_view name) {
  return a.detectors.empty() || std::find(a.detectors.begin(), a.detectors.end(), name) != a.detectors.end();
}

std::string number_cell(double v) {
  return std::isfinite(v) ? fmt::format("{:.5f}", v) : "";
}

}  // namespace

int run_detect_recording(const DetectArgs& a) {
  // The body is a tool: a tool file (.toml) or a body file (JSON).
  auto tool = std::filesystem::path(a.body_path).extension() == ".toml" ? io::read_tool_file(a.body_path)
                                                                         : io::read_body_file(a.body_path);
  if (!tool) {
    fmt::print(stderr, "error: --body: {}\n", tool.error().message);
    return kExitInputError;
  }
  if (tool->sensors.size() < 2) {
    fmt::print(stderr, "error: --body: {}: tool '{}' has {} EM sensors; the detectors need at least 2\n", a.body_path,
               tool->name, tool->sensors.size());
    return kExitInputError;
  }
  auto recording = io::read_sensor_recording(a.in_path);
  if (!recording) {
    fmt::print(stderr, "error: --in: {}\n", recording.error().message);
    return kExitInputError;
  }
  if (std::find(a.detectors.begin(), a.detectors.end(), "optical-cross-check") != a.detectors.end()) {
    fmt::print(stderr,
               "error: --detectors: optical-cross-check needs optical poses, which a recording of EM sensors "
               "does not have\n");
    return kExitUsage;
  }

  const detection::RigidBody body = detection::rigid_body_of(*tool);
  // Recording sensor index -> body sensor index (or none).
  std::vector<std::ptrdiff_t> slot(recording->sensor_names.size(), -1);
  for (std::size_t s = 0; s < body.sensors.size(); ++s) {
    const auto it = std::find(recording->sensor_names.begin(), recording->sensor_names.end(), body.sensors[s]);
    if (it == recording->sensor_names.end()) {
      fmt::print(stderr, "error: {}: body sensor '{}' never appears in {} (its sensors: {})\n", a.body_path,
                 body.sensors[s], a.in_path, fmt::join(recording->sensor_names, ", "));
      return kExitInputError;
    }
    slot[static_cast<std::size_t>(it - recording->sensor_names.begin())] = static_cast<std::ptrdiff_t>(s);
  }

  // Without --calibration the readings stay in the EM frame, uncorrected (an identity
  // registration without a field model).
  field::Calibration calibration;
  if (!a.calibration_path.empty()) {
    auto cal = field::read_calibration_file(a.calibration_path);
    if (!cal) {
      fmt::print(stderr, "error: --calibration: {}\n", cal.error().message);
      return kExitInputError;
    }
    calibration = std::move(*cal);
  }
  const field::EmCorrector corrector(calibration);

  detection::NoiseModel noise;
  // EM position noise lies mostly in the two axes across the emitter direction: RMS / sqrt(2)
  // per axis bounds it (conservative, as for the simulated device).
  noise.sigma_ref_mm = a.noise_rms_mm / std::sqrt(2.0);
  noise.range_ref_mm = a.noise_range_mm;
  const std::size_t n = body.sensors.size();
  const bool use_pair = wanted(a, "pair-distance");
  const bool use_shape = wanted(a, "shape") && n >= 3;
  const bool use_quality = wanted(a, "device-quality") && recording->has_quality && a.quality_threshold.has_value();
  const bool use_temporal = wanted(a, "temporal");
  if (wanted(a, "device-quality") && recording->has_quality && !a.quality_threshold && !a.detectors.empty()) {
    fmt::print(stderr, "error: --detectors device-quality needs --quality-threshold (in the device's unit)\n");
    return kExitUsage;
  }
  const int count = int(use_pair) + int(use_shape) + int(use_quality) + int(use_temporal);
  if (count == 0) {
    fmt::print(stderr, "error: none of the chosen detectors applies to this body and recording\n");
    return kExitUsage;
  }
  detection::DetectorSetOptions set;
  set.fixed_threshold_mm = a.threshold_mm;
  set.noise = noise;
  set.false_alarm_rate.fill(a.false_alarm_rate / count);
  set.detectors = (use_pair ? 1u << 0 : 0u) | (use_shape ? 1u << 1 : 0u) | (use_quality ? 1u << 3 : 0u) |
                  (use_temporal ? 1u << 4 : 0u);
  if (a.quality_threshold) set.quality_threshold = *a.quality_threshold;
  auto combined = detection::make_detector_set(body, set);
  if (!combined) {
    fmt::print(stderr, "error: {}: {}\n", a.body_path, combined.error().message);
    return kExitInputError;
  }

  std::string csv = "t,distorted,statistic_mm,threshold_mm,reasons,valid_sensors";
  for (std::size_t k = 0; k < combined->size(); ++k) {
    fmt::format_to(std::back_inserter(csv), ",{0}_statistic,{0}_threshold,{0}_fired", combined->detector(k).name());
  }
  csv += '\n';
  std::vector<detection::SensorReading> readings(n);
  std::vector<std::size_t> alarms(combined->size(), 0), judged(combined->size(), 0);
  std::size_t frames_distorted = 0, frames_judged = 0, outside = 0;
  for (const io::RecordedFrame& frame : recording->frames) {
    std::fill(readings.begin(), readings.end(), detection::SensorReading{});
    std::size_t valid = 0;
    for (const io::RecordedReading& r : recording->readings_of(frame)) {
      if (slot[r.sensor] < 0 || !r.valid) continue;
      // The engine's conversion and its rule for readings outside the volume (em_input.hpp).
      const fusion::EmSensorInput in = fusion::corrected_em_input(
          corrector, TrackingStatus::Ok, r.p_mm, r.has_orientation ? &r.q : nullptr, r.quality);
      if (in.status == TrackingStatus::OutOfVolume) ++outside;
      if (!fusion::judged_by_detectors(in)) continue;
      readings[static_cast<std::size_t>(slot[r.sensor])] = in.reading;
      ++valid;
    }
    detection::BodySnapshot snapshot;
    snapshot.t_s = frame.t_s;
    snapshot.sensors = readings;
    const detection::CombinedDecision d = combined->evaluate(snapshot);
    // The geometric check's statistic: the first detector (pair-distance or shape) that judged.
    double statistic = std::numeric_limits<double>::quiet_NaN(), threshold = statistic;
    for (std::size_t k = 0; k < d.count; ++k) {
      const std::string_view name = combined->detector(k).name();
      if (d.decisions[k].evaluated && (name == "shape" || (name == "pair-distance" && !use_shape))) {
        statistic = d.decisions[k].statistic;
        threshold = d.decisions[k].threshold;
      }
      if (d.decisions[k].evaluated) ++judged[k];
      if (d.decisions[k].distorted) ++alarms[k];
    }
    if (d.evaluated != 0) ++frames_judged;
    if (d.distorted) ++frames_distorted;
    fmt::format_to(std::back_inserter(csv), "{:.6f},{:d},{},{},{},{}", frame.t_s, d.distorted ? 1 : 0,
                   number_cell(statistic), number_cell(threshold), combined->reasons_text(d), valid);
    for (std::size_t k = 0; k < d.count; ++k) {
      const detection::Decision& dk = d.decisions[k];
      if (dk.evaluated) {
        fmt::format_to(std::back_inserter(csv), ",{},{},{:d}", number_cell(dk.statistic), number_cell(dk.threshold),
                       dk.distorted ? 1 : 0);
      } else {
        csv += ",,,";
      }
    }
    csv += '\n';
  }

  std::error_code ec;
  std::filesystem::create_directories(a.out_dir, ec);
  if (ec) {
    fmt::print(stderr, "error: --out {}: {}\n", a.out_dir, ec.message());
    return kExitInputError;
  }
  const std::filesystem::path out_dir = a.out_dir;
  if (auto w = io::write_text_file_atomic(out_dir / "detections.csv", csv); !w) {
    fmt::print(stderr, "error: {}\n", w.error().message);
    return kExitInputError;
  }
  nlohmann::json per = nlohmann::json::array();
  fmt::print("body {} ({} sensors), {} frames from {}\n", body.name, n, recording->frames.size(), a.in_path);
  for (std::size_t k = 0; k < combined->size(); ++k) {
    const double rate = judged[k] == 0 ? std::numeric_limits<double>::quiet_NaN()
                                       : static_cast<double>(alarms[k]) / static_cast<double>(judged[k]);
    per.push_back({{"detector", combined->detector(k).name()},
                   {"judged", judged[k]},
                   {"alarms", alarms[k]},
                   {"alarm_rate", finite_or_null(rate)}});
    fmt::print("  {:<16} judged {:>7}, alarms {:>7} ({:.2f} %)\n", combined->detector(k).name(), judged[k], alarms[k],
               100.0 * rate);
  }
  fmt::print("  {:<16} judged {:>7}, alarms {:>7}\n", "combined", frames_judged, frames_distorted);
  if (outside > 0) {
    fmt::print("  {} readings outside the calibrated volume were not judged\n", outside);
  }
  nlohmann::json summary = {
      {"input", a.in_path},
      {"body", body.name},
      {"sensors", body.sensors},
      {"frames", recording->frames.size()},
      {"frames_judged", frames_judged},
      {"frames_distorted", frames_distorted},
      {"readings_outside_volume", outside},
      {"thresholds",
       {{"mode", a.threshold_mm > 0.0 ? "fixed" : "noise-model"},
        {"fixed_mm", a.threshold_mm},
        {"false_alarm_rate", a.false_alarm_rate},
        {"noise_rms_mm", a.noise_rms_mm},
        {"noise_range_mm", a.noise_range_mm},
        {"quality_threshold", a.quality_threshold ? nlohmann::json(*a.quality_threshold) : nlohmann::json(nullptr)}}},
      {"detectors", per}};
  if (auto w = write_json_file(out_dir / "summary.json", summary); !w) {
    fmt::print(stderr, "error: {}\n", w.error().message);
    return kExitInputError;
  }
  fmt::print("written: {} (detections.csv, summary.json)\n", a.out_dir);
  return kExitOk;
}

}  // namespace hybridtrack::app
