// `hybridtrack register`: paired-point rigid registration from a CSV of point pairs.
#include <cstdint>
#include <string>

#include <fmt/core.h>
#include <fmt/ranges.h>

#include "commands.hpp"
#include "hybridtrack/io/point_pairs_csv.hpp"
#include "hybridtrack/registration/point_registration.hpp"
#include "hybridtrack/registration/robust_registration.hpp"
#include "json_output.hpp"

namespace hybridtrack::app {
namespace {

struct RegisterArgs {
  std::string pairs_path;
  std::string out_path;
  bool robust = false;
  bool scale = false;
  double threshold_mm = 0.0;
  std::uint64_t seed = 1;
};

int run_register(const RegisterArgs& args) {
  auto pairs = io::read_point_pairs_csv(args.pairs_path);
  if (!pairs) {
    fmt::print(stderr, "error: {}\n", pairs.error().message);
    return kExitInputError;
  }
  registration::RegistrationReport fit;
  std::vector<double> residuals;
  std::vector<std::size_t> rejected;
  bool usable = false;
  nlohmann::json j;
  if (args.robust) {
    if (args.scale || !pairs->weights.empty()) {
      fmt::print(stderr, "error: --robust does not use --scale or a weight column; drop one of them\n");
      return kExitInputError;
    }
    registration::RobustRegistrationOptions options;
    options.seed = args.seed;
    options.inlier_threshold_mm = args.threshold_mm;
    auto report = registration::register_points_robust(pairs->moving, pairs->fixed, options);
    if (!report) {
      fmt::print(stderr, "error: {}: {}\n", args.pairs_path, report.error().message);
      return kExitInputError;
    }
    usable = report->usable();
    fit = report->fit;
    residuals = report->residuals_mm;
    rejected = report->rejected;
    j["inlier_threshold_mm"] = report->inlier_threshold_mm;
    j["robust_sigma_mm"] = report->robust_sigma_mm;
    j["trials"] = report->trials;
  } else {
    registration::RegistrationOptions options;
    options.weights = pairs->weights;
    options.estimate_scale = args.scale;
    auto report = registration::register_points(pairs->moving, pairs->fixed, options);
    if (!report) {
      fmt::print(stderr, "error: {}: {}\n", args.pairs_path, report.error().message);
      return kExitInputError;
    }
    usable = report->usable();
    fit = *report;
    residuals = report->residuals_mm;
  }
  double max_residual = 0.0;
  std::size_t max_index = 0;
  std::vector<bool> is_rejected(residuals.size(), false);
  for (const std::size_t i : rejected) is_rejected[i] = true;
  for (std::size_t i = 0; i < residuals.size(); ++i) {
    if (!is_rejected[i] && residuals[i] > max_residual) {
      max_residual = residuals[i];
      max_index = i;
    }
  }
  const double fle = fit.estimated_fle_rms_mm();
  const double tre_centroid = fit.predicted_tre_mm(fit.centroid_moving, fle);

  fmt::print("T_fixed_moving (row-major, mm):\n");
  print_matrix(fit.T_fixed_moving);
  if (args.scale) fmt::print("scale:                {:.6f}\n", fit.scale);
  fmt::print("pairs:                {} used of {}\n", fit.pair_count, pairs->moving.size());
  fmt::print("FRE (RMS):            {:.4f} mm\n", fit.fre_rms_mm);
  fmt::print("max residual:         {:.4f} mm (pair {} in file order{})\n", max_residual, max_index,
             rejected.empty() ? "" : ", over the inliers");
  fmt::print("estimated FLE (RMS):  {:.4f} mm\n", fle);
  fmt::print("predicted TRE:        {:.4f} mm at the centroid of the moving points\n", tre_centroid);
  if (fit.reflection_corrected) fmt::print("note: the unconstrained SVD solution was a reflection; corrected\n");
  if (args.robust) fmt::print("rejected:             {} pairs [{}]\n", rejected.size(), fmt::join(rejected, ", "));
  if (!usable) fmt::print(stderr, "warning: the registration is not usable (more than half the pairs rejected)\n");

  j["T_fixed_moving"] = to_json_row_major(fit.T_fixed_moving);
  j["scale"] = fit.scale;
  j["fre_rms_mm"] = fit.fre_rms_mm;
  j["max_residual_mm"] = max_residual;
  j["residuals_mm"] = residuals;
  j["rejected"] = rejected;
  j["pair_count"] = pairs->moving.size();
  j["inlier_count"] = fit.pair_count;
  j["singular_values_moving_mm"] = to_json(fit.singular_values_moving);
  j["reflection_corrected"] = fit.reflection_corrected;
  j["estimated_fle_rms_mm"] = fle;
  j["predicted_tre_at_centroid_mm"] = tre_centroid;
  j["robust"] = args.robust;
  j["usable"] = usable;
  if (!args.out_path.empty()) {
    if (auto w = write_json_file(args.out_path, j); !w) {
      fmt::print(stderr, "error: {}\n", w.error().message);
      return kExitInputError;
    }
  }
  return usable ? kExitOk : kExitNotUsable;
}

}  // namespace

void add_register_command(CLI::App& app, int& exit_code) {
  auto args = std::make_shared<RegisterArgs>();
  CLI::App* cmd = app.add_subcommand("register", "Rigid point registration (paper eq. 1) from a CSV of point pairs");
  cmd->add_option("--pairs", args->pairs_path,
                  "CSV with header moving_x,moving_y,moving_z,fixed_x,fixed_y,fixed_z[,weight] (mm)")
      ->required();
  cmd->add_option("--out", args->out_path, "Write the report as JSON to this file");
  cmd->add_flag("--robust", args->robust, "Reject outlier pairs (least median of squares, then refit)");
  cmd->add_flag("--scale", args->scale, "Also estimate an isotropic scale (diagnostic)");
  cmd->add_option("--threshold", args->threshold_mm, "Robust: fixed inlier threshold in mm (default: from the data)")
      ->check(non_negative_number());
  cmd->add_option("--seed", args->seed, "Robust: seed of the subset sampler");
  cmd->callback([args, &exit_code] { exit_code = run_register(*args); });
}

}  // namespace hybridtrack::app
