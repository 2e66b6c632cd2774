#pragma once
// The options of `hybridtrack detect` (cmd_detect.cpp), shared by its two modes.

#include <cstdint>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

namespace hybridtrack::app {

struct DetectArgs {
  std::string scenario;   ///< --scenario: built-in name or scene file
  std::string in_path;    ///< --in: recording CSV
  std::string body_path;  ///< --body: tool file (.toml) or body file (JSON)
  std::string out_dir;
  std::vector<std::string> detectors;  ///< empty: all that apply
  double threshold_mm = 0.0;           ///< > 0: fixed thresholds (mm)
  double false_alarm_rate = 0.02;      ///< per body and sample, all detectors together
  std::optional<double> quality_threshold;
  std::string calibration_path;
  std::string method = "poly";
  std::optional<double> calibrate_until_s;
  std::optional<std::uint64_t> seed;
  double optical_sigma_mm = 0.15;
  double cross_check_smoothing = 0.2;
  double t_from_s = 0.0;
  std::optional<double> t_to_s;
  double noise_rms_mm = 0.5;  ///< --in: RMS 3-D jitter at noise_range_mm
  double noise_range_mm = 305.0;
  bool quiet = false;
};

/// `detect --in FILE --body BODY` (cmd_detect_recording.cpp).
int run_detect_recording(const DetectArgs& args);

}  // namespace hybridtrack::app
