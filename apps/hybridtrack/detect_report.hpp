#pragma once
// The outputs of `hybridtrack detect --scenario` (docs/file-formats.md): per-sample
// decisions (detections.csv), ROC data (roc.csv), the paper's Figs. 5-6 (figures.csv), and
// the tables as JSON (report.json) and Markdown (report.md).

#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/experiments/detection_experiment.hpp"

namespace hybridtrack::app {

/// What the report says about how the experiment was set up (already JSON, written as given).
struct DetectReportContext {
  nlohmann::json setup;  ///< scenario, seeds, calibration, thresholds
};

/// Writes detections.csv, roc.csv, figures.csv, report.json and report.md into `out_dir`, and returns the
/// report (also printed by the command).
Result<nlohmann::json> write_detect_report(const std::filesystem::path& out_dir,
                                           const experiments::DetectionExperiment& experiment,
                                           const DetectReportContext& context);

/// The report's Markdown text.
std::string detect_report_markdown(const nlohmann::json& report);

}  // namespace hybridtrack::app
