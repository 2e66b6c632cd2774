// `hybridtrack handeye`: the sensor-to-marker offset and the EM-to-optical registration
// from static pose pairs: the closed-form hand-eye solution A X = Y B refined by nonlinear
// least squares, beside the paper's baseline (section 2.2: a Monte-Carlo search of the
// offset vector, alternated here with the SVD registration of eq. 1 until both settle).
#include <algorithm>
#include <memory>
#include <string>
#include <vector>

#include <fmt/core.h>
#include <fmt/ranges.h>

#include "commands.hpp"
#include "hybridtrack/io/tool_file.hpp"
#include "hybridtrack/core/statistics.hpp"
#include "hybridtrack/io/calibration_csv.hpp"
#include "hybridtrack/registration/hand_eye.hpp"
#include "hybridtrack/registration/offset_search.hpp"
#include "hybridtrack/registration/point_registration.hpp"
#include "json_output.hpp"

namespace hybridtrack::app {
namespace {

struct HandEyeArgs {
  std::string pairs_path;
  std::string out_path;
  std::string tool_path;    ///< tool file to write T_tool_sensor into
  std::string sensor_name;  ///< its sensor
  bool no_robust = false;
  bool no_refine = false;
  bool no_baseline = false;
  double lever_mm = 100.0;
  std::uint64_t seed = 1;
};

/// The paper's tool calibration as a baseline: position offset o only (no sensor orientation).
struct Baseline {
  Eigen::Vector3d p_sensor_in_marker = Eigen::Vector3d::Zero();
  Pose T_opt_em;
  std::vector<double> residuals_mm;
  int rounds = 0;
  bool settled = false;
};

/// Alternates the SVD registration (eq. 1) of the EM positions to the marker-predicted
/// sensor positions A_i o with the Monte-Carlo offset search under that registration,
/// starting from o = 0, until o moves less than 0.01 mm (at most 30 rounds).
Result<Baseline> paper_baseline(const io::HandEyePairs& pairs, const std::vector<bool>& keep, std::uint64_t seed) {
  std::vector<Pose> A;
  std::vector<Eigen::Vector3d> p_em;
  for (std::size_t i = 0; i < keep.size(); ++i) {
    if (!keep[i]) continue;
    A.push_back(pairs.T_opt_marker[i]);
    p_em.push_back(pairs.T_em_sensor[i].translation());
  }
  Baseline b;
  registration::OffsetSearchOptions options;
  options.initial_half_width_mm = 250.0;
  options.seed = seed;
  constexpr int kMaxRounds = 30;
  std::vector<Eigen::Vector3d> p_opt(A.size());
  for (int round = 1; round <= kMaxRounds; ++round) {
    b.rounds = round;
    for (std::size_t i = 0; i < A.size(); ++i) p_opt[i] = A[i] * b.p_sensor_in_marker;
    auto reg = registration::register_points(p_em, p_opt);
    if (!reg) return std::unexpected(reg.error());
    b.T_opt_em = reg->T_fixed_moving;
    options.initial_offset_mm = b.p_sensor_in_marker;
    auto mc = registration::search_offset_monte_carlo(A, p_em, b.T_opt_em, options);
    if (!mc) return std::unexpected(mc.error());
    const double moved = (mc->p_sensor_in_marker - b.p_sensor_in_marker).norm();
    b.p_sensor_in_marker = mc->p_sensor_in_marker;
    b.residuals_mm = mc->residuals_mm;
    if (moved < 0.01) {
      b.settled = true;
      break;
    }
  }
  return b;
}

int run_handeye(const HandEyeArgs& a) {
  auto pairs = io::read_hand_eye_pairs(a.pairs_path);
  if (!pairs) {
    fmt::print(stderr, "error: {}\n", pairs.error().message);
    return kExitInputError;
  }
  registration::HandEyeOptions options;
  options.robust = !a.no_robust;
  options.refine = !a.no_refine;
  options.lever_mm = a.lever_mm;
  options.seed = a.seed;
  auto report = registration::solve_hand_eye(pairs->T_opt_marker, pairs->T_em_sensor, options);
  if (!report) {
    fmt::print(stderr, "error: {}: {}\n", a.pairs_path, report.error().message);
    return kExitInputError;
  }
  std::vector<bool> keep(pairs->T_em_sensor.size(), true);
  for (const std::size_t i : report->rejected) keep[i] = false;
  std::vector<std::size_t> rejected_lines;
  for (const std::size_t i : report->rejected) rejected_lines.push_back(pairs->line[i]);
  std::vector<double> kept_rotation;
  for (std::size_t i = 0; i < keep.size(); ++i)
    if (keep[i]) kept_rotation.push_back(report->rotation_residuals_deg[i]);
  const Summary rotation = summarize(kept_rotation);

  fmt::print("poses:             {} read, {} rejected{}\n", pairs->T_em_sensor.size(), report->rejected.size(),
             report->rejected.empty() ? "" : fmt::format(" (lines {})", fmt::join(rejected_lines, ", ")));
  fmt::print("T_marker_sensor (X, row-major, mm):\n");
  print_matrix(report->T_marker_sensor);
  fmt::print("T_opt_em (Y, row-major, mm):\n");
  print_matrix(report->T_opt_em);
  fmt::print("position residual: median {:.3f} mm, RMS {:.3f} mm, max {:.3f} mm (kept poses)\n",
             report->position_residual_median_mm, report->position_residual_rms_mm,
             report->position_residual_max_mm);
  fmt::print("rotation residual: median {:.3f} deg, max {:.3f} deg\n", rotation.median, rotation.max);
  fmt::print("conditioning:      rotation spread {:.1f} deg, off-axis spread {:.1f} deg, condition {:.3g}\n",
             report->rotation_spread_deg, report->rotation_axis_spread_deg, report->condition);

  nlohmann::json j;
  j["T_marker_sensor"] = to_json_row_major(report->T_marker_sensor);
  j["T_opt_em"] = to_json_row_major(report->T_opt_em);
  j["position_residual_median_mm"] = report->position_residual_median_mm;
  j["position_residual_max_mm"] = report->position_residual_max_mm;
  j["position_residual_rms_mm"] = report->position_residual_rms_mm;
  j["position_residuals_mm"] = report->position_residuals_mm;
  j["rotation_residuals_deg"] = report->rotation_residuals_deg;
  j["rotation_residual_median_deg"] = rotation.median;
  j["rotation_residual_max_deg"] = rotation.max;
  j["rejected"] = report->rejected;
  j["rejected_lines"] = rejected_lines;
  j["pose_count"] = report->pose_count;
  j["rotation_spread_deg"] = report->rotation_spread_deg;
  j["rotation_axis_spread_deg"] = report->rotation_axis_spread_deg;
  j["condition"] = report->condition;
  j["iterations"] = report->iterations;
  j["converged"] = report->converged;
  j["robust"] = options.robust;
  j["usable"] = report->usable();
  j["degeneracy"] = report->degeneracy();

  if (!a.no_baseline) {
    auto b = paper_baseline(*pairs, keep, a.seed);
    if (!b) {
      fmt::print(stderr, "warning: paper baseline failed: {}\n", b.error().message);
      j["paper_baseline"] = nullptr;
    } else {
      const Summary s = summarize(b->residuals_mm);
      const Eigen::Vector3d o = b->p_sensor_in_marker;
      const Eigen::Vector3d x = report->T_marker_sensor.translation();
      fmt::print("paper baseline:    offset ({:.3f}, {:.3f}, {:.3f}) mm, {:.3f} mm from the hand-eye offset;\n"
                 "                   residual median {:.3f} mm, max {:.3f} mm ({} rounds of SVD + Monte-Carlo{})\n",
                 o.x(), o.y(), o.z(), (o - x).norm(), s.median, s.max, b->rounds,
                 b->settled ? "" : ", not settled");
      j["paper_baseline"] = {{"method", "alternating SVD registration (eq. 1) and Monte-Carlo offset search (2.2)"},
                             {"p_sensor_in_marker_mm", to_json(o)},
                             {"T_opt_em", to_json_row_major(b->T_opt_em)},
                             {"position_residual_median_mm", s.median},
                             {"position_residual_max_mm", s.max},
                             {"rounds", b->rounds},
                             {"settled", b->settled}};
    }
  }
  if (!a.out_path.empty()) {
    if (auto w = write_json_file(a.out_path, j); !w) {
      fmt::print(stderr, "error: {}\n", w.error().message);
      return kExitInputError;
    }
  }
  if (!report->usable()) {
    fmt::print(stderr, "warning: the hand-eye calibration is not usable: {}\n", report->degeneracy());
    if (!a.tool_path.empty()) fmt::print(stderr, "warning: --tool: {} left as it was\n", a.tool_path);
    return kExitNotUsable;
  }
  // The measured T_marker_sensor goes into the tool file: the marker frame is the tool frame.
  if (!a.tool_path.empty()) {
    auto tool = io::read_tool_file(a.tool_path);
    if (!tool) {
      fmt::print(stderr, "error: --tool: {}\n", tool.error().message);
      return kExitInputError;
    }
    const auto sensor = std::find_if(tool->sensors.begin(), tool->sensors.end(),
                                     [&](const ToolSensor& s) { return s.name == a.sensor_name; });
    if (sensor == tool->sensors.end()) {
      fmt::print(stderr, "error: --sensor: '{}' is not a sensor of tool '{}' ({})\n", a.sensor_name, tool->name,
                 a.tool_path);
      return kExitInputError;
    }
    sensor->T_tool_sensor = report->T_marker_sensor;
    sensor->measured = true;
    sensor->provenance = fmt::format("handeye {}: {} rows, position residual RMS {:.3f} mm", a.pairs_path,
                                     report->position_residuals_mm.size() - report->rejected.size(),
                                     report->position_residual_rms_mm);
    if (auto w = io::write_tool_file(a.tool_path, *tool); !w) {
      fmt::print(stderr, "error: --tool: {}\n", w.error().message);
      return kExitInputError;
    }
    fmt::print("tool file: {} (T_tool_sensor of '{}' written)\n", a.tool_path, a.sensor_name);
  }
  return kExitOk;
}

}  // namespace

void add_handeye_command(CLI::App& app, int& exit_code) {
  auto a = std::make_shared<HandEyeArgs>();
  CLI::App* cmd = app.add_subcommand(
      "handeye", "Sensor-to-marker offset and EM-to-optical registration from static pose pairs (AX = YB)");
  cmd->add_option("--pairs", a->pairs_path,
                  "CSV with em_x..em_z,em_qw..em_qz (EM sensor pose) and opt_x..opt_z,opt_qw..opt_qz (marker pose)")
      ->required();
  cmd->add_option("--out", a->out_path, "Write the report as JSON to this file");
  cmd->add_option("--tool", a->tool_path, "Tool file to write the measured T_tool_sensor into (when usable)")
      ->check(CLI::ExistingFile);
  cmd->add_option("--sensor", a->sensor_name, "With --tool: the tool file's sensor the pairs are of");
  cmd->add_flag("--no-robust", a->no_robust, "Use every row (no outlier rejection)");
  cmd->add_flag("--no-refine", a->no_refine, "Closed form only (no Levenberg-Marquardt refinement)");
  cmd->add_flag("--no-baseline", a->no_baseline, "Skip the paper's Monte-Carlo offset baseline");
  cmd->add_option("--lever", a->lever_mm, "Refinement: weight of rotation against translation (mm per rad)")
      ->check(positive_number());
  cmd->add_option("--seed", a->seed, "Seed of the robust subset sampler and the Monte-Carlo search");
  cmd->callback([a, &exit_code] {
    if (a->tool_path.empty() != a->sensor_name.empty()) {
      fmt::print(stderr, "error: --tool and --sensor go together (the tool file and which of its sensors)\n");
      exit_code = kExitUsage;
      return;
    }
    exit_code = run_handeye(*a);
  });
}

}  // namespace hybridtrack::app
