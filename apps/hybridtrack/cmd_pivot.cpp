// `hybridtrack pivot`: pivot calibration of a tracked tool's tip.
#include <string>
#include <vector>

#include <fmt/core.h>
#include <fmt/ranges.h>

#include "commands.hpp"
#include "hybridtrack/io/tool_file.hpp"
#include "hybridtrack/io/pose_series.hpp"
#include "hybridtrack/registration/pivot_calibration.hpp"
#include "json_output.hpp"

namespace hybridtrack::app {
namespace {

struct PivotArgs {
  std::string poses_path;
  std::string transform;
  std::string out_path;
  std::string tool_path;
  bool no_robust = false;
  double max_condition = 50.0;
  double max_rms_mm = 5.0;
};

int run_pivot(const PivotArgs& args) {
  io::PoseSeriesOptions read_options;
  read_options.transform_name = args.transform;
  auto series = io::read_pose_series(args.poses_path, read_options);
  if (!series) {
    fmt::print(stderr, "error: {}\n", series.error().message);
    return kExitInputError;
  }
  std::vector<Pose> poses;
  poses.reserve(series->poses.size());
  for (const io::TimedPose& p : series->poses) poses.push_back(p.T_tracker_tool);

  registration::PivotOptions options;
  options.robust = !args.no_robust;
  options.max_condition = args.max_condition;
  options.max_rms_mm = args.max_rms_mm;
  auto report = registration::calibrate_pivot(poses, options);
  if (!report) {
    fmt::print(stderr, "error: {}: {}\n", args.poses_path, report.error().message);
    return kExitInputError;
  }
  std::vector<std::size_t> rejected_sources;
  for (const std::size_t i : report->rejected) rejected_sources.push_back(series->poses[i].source_index);

  const Eigen::Vector3d& tip = report->p_tip_in_tool;
  const Eigen::Vector3d& pivot = report->p_pivot_in_tracker;
  if (!series->transform_name.empty()) fmt::print("transform:        {}\n", series->transform_name);
  fmt::print("poses:            {} used, {} rejected, {} skipped (status not OK)\n",
             poses.size() - report->rejected.size(), report->rejected.size(), series->skipped);
  fmt::print("tip in tool:      {:10.4f} {:10.4f} {:10.4f} mm (1-sigma {:.3f} {:.3f} {:.3f} mm)\n", tip.x(), tip.y(),
             tip.z(), report->tip_sd_mm.x(), report->tip_sd_mm.y(), report->tip_sd_mm.z());
  fmt::print("pivot in tracker: {:10.4f} {:10.4f} {:10.4f} mm\n", pivot.x(), pivot.y(), pivot.z());
  fmt::print("tip residual:     RMS {:.4f} mm, max {:.4f} mm\n", report->rms_mm, report->max_mm);
  fmt::print("conditioning:     condition number {:.3g}, rotation spread {:.1f} deg\n", report->condition_number,
             report->rotation_spread_deg);
  const std::string why = report->degeneracy();
  if (!why.empty()) fmt::print(stderr, "warning: calibration not usable: {}\n", why);

  nlohmann::json j;
  j["tip_in_tool"] = to_json(tip);
  j["pivot_in_tracker"] = to_json(pivot);
  j["rms_mm"] = report->rms_mm;
  j["max_mm"] = report->max_mm;
  j["rejected_count"] = report->rejected.size();
  j["rejected"] = rejected_sources;
  j["pose_count"] = poses.size();
  j["skipped_count"] = series->skipped;
  j["condition_number"] = report->condition_number;
  j["rotation_spread_deg"] = report->rotation_spread_deg;
  j["tip_sd_mm"] = to_json(report->tip_sd_mm);
  j["robust"] = options.robust;
  j["usable"] = why.empty();
  j["warning"] = why;
  if (!series->transform_name.empty()) j["transform"] = series->transform_name;
  if (!args.out_path.empty()) {
    if (auto w = write_json_file(args.out_path, j); !w) {
      fmt::print(stderr, "error: {}\n", w.error().message);
      return kExitInputError;
    }
  }
  // The measured tip goes into the tool file (only a usable one).
  if (!args.tool_path.empty() && why.empty()) {
    auto tool = io::read_tool_file(args.tool_path);
    if (!tool) {
      fmt::print(stderr, "error: --tool: {}\n", tool.error().message);
      return kExitInputError;
    }
    tool->p_tip_in_tool_mm = tip;
    tool->tip_provenance = fmt::format("pivot {} over {} poses: RMS {:.3f} mm", args.poses_path,
                                       poses.size() - report->rejected.size(), report->rms_mm);
    if (auto w = io::write_tool_file(args.tool_path, *tool); !w) {
      fmt::print(stderr, "error: --tool: {}\n", w.error().message);
      return kExitInputError;
    }
    fmt::print("tool file:        {} (tip written)\n", args.tool_path);
  } else if (!args.tool_path.empty()) {
    fmt::print(stderr, "warning: --tool: {} left as it was (the calibration is not usable)\n", args.tool_path);
  }
  return why.empty() ? kExitOk : kExitNotUsable;
}

}  // namespace

void add_pivot_command(CLI::App& app, int& exit_code) {
  auto args = std::make_shared<PivotArgs>();
  CLI::App* cmd = app.add_subcommand("pivot", "Pivot calibration: tool tip offset and pivot point from tool poses");
  cmd->add_option("--poses", args->poses_path,
                  "Pose CSV (tx,ty,tz,qw,qx,qy,qz or m00..m33), a folder of 4x4 matrix files, or a PLUS .igs.mha")
      ->required();
  cmd->add_option("--transform", args->transform, "Sequence files: the transform to use, e.g. StylusToTracker");
  cmd->add_option("--out", args->out_path, "Write the report as JSON to this file");
  cmd->add_option("--tool", args->tool_path, "Tool file to write the measured tip into (when usable)")
      ->check(CLI::ExistingFile);
  cmd->add_flag("--no-robust", args->no_robust, "Plain least squares over all poses (no outlier rejection)");
  cmd->add_option("--max-condition", args->max_condition, "Largest acceptable condition number (too little rotation)")
      ->check(positive_number());
  cmd->add_option("--max-rms", args->max_rms_mm, "Largest acceptable 3-D tip residual RMS in mm (default 5)")
      ->check(positive_number());
  cmd->callback([args, &exit_code] { exit_code = run_pivot(*args); });
}

}  // namespace hybridtrack::app
