// `hybridtrack calibrate`: EM-to-optical registration (paper eq. 1) and a static field
// model (eqs. 2-3) from calibration pairs, with a cross-validated report, written as a
// calibration file.
#include <chrono>
#include <cmath>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include <fmt/chrono.h>
#include <fmt/core.h>
#include <fmt/ranges.h>

#include "commands.hpp"
#include "hybridtrack/field/calibrate.hpp"
#include "hybridtrack/field/calibration_file.hpp"
#include "hybridtrack/field/polynomial_model.hpp"
#include "hybridtrack/io/calibration_csv.hpp"
#include "hybridtrack/io/text_file.hpp"
#include "json_output.hpp"

namespace hybridtrack::app {
namespace {

struct CalibrateArgs {
  std::string pairs_path;
  std::string method;
  std::string out_path;
  std::string report_path;
  std::vector<std::string> sensors;
  double t_from_s = -std::numeric_limits<double>::infinity();
  double t_to_s = std::numeric_limits<double>::infinity();
  std::string handeye_path;
  double grid_spacing_mm = 50.0;
  int degree = -1;
  int max_degree = 6;
  double lambda = 1e-6;
  double smoothing = 1e-3;
  std::size_t max_centres = 3000;
  int folds = 5;
  double cv_block_mm = 50.0;
  std::uint64_t seed = 1;
  double volume_margin_mm = 5.0;
  double support_cell_mm = 25.0;
  std::string out_of_volume = "pass";
  std::string em_device = "unknown";
  std::string optical_device = "unknown";
  bool robust = false;
  bool no_orientation = false;
};

std::string now_utc() {
  return fmt::format("{:%Y-%m-%dT%H:%M:%SZ}", std::chrono::floor<std::chrono::seconds>(std::chrono::system_clock::now()));
}

/// T_marker_sensor from a `hybridtrack handeye` report.
Result<Pose> read_handeye_offset(const std::string& path) {
  auto text = io::read_text_file(path);
  if (!text) return std::unexpected(text.error());
  const nlohmann::json j = nlohmann::json::parse(*text, nullptr, false);
  if (j.is_discarded() || !j.is_object() || !j.contains("T_marker_sensor") || !j["T_marker_sensor"].is_array() ||
      j["T_marker_sensor"].size() != 16) {
    return fail(ErrorCode::Parse, fmt::format("{}: not a hand-eye report (needs T_marker_sensor, 16 numbers)", path));
  }
  Eigen::Matrix4d M;
  for (int k = 0; k < 16; ++k) {
    const auto& v = j["T_marker_sensor"][static_cast<std::size_t>(k)];
    if (!v.is_number()) return fail(ErrorCode::Parse, fmt::format("{}: T_marker_sensor[{}] is not a number", path, k));
    M(k / 4, k % 4) = v.get<double>();
  }
  auto T = Pose::from_matrix(M);
  if (!T) return fail(ErrorCode::Parse, fmt::format("{}: T_marker_sensor: {}", path, T.error().message));
  return *T;
}

std::string fmt_mm(double v) { return std::isfinite(v) ? fmt::format("{:.3f} mm", v) : "n/a"; }
std::string fmt_deg(double v) { return std::isfinite(v) ? fmt::format("{:.3f} deg", v) : "n/a (no orientations)"; }

int run_calibrate(const CalibrateArgs& a) {
  auto policy = field::parse_out_of_volume_policy(a.out_of_volume);
  if (!policy) {
    fmt::print(stderr, "error: --out-of-volume: {}\n", policy.error().message);
    return kExitUsage;
  }
  auto pairs = io::read_calibration_pairs(a.pairs_path, {a.sensors, a.t_from_s, a.t_to_s});
  if (!pairs) {
    fmt::print(stderr, "error: {}\n", pairs.error().message);
    return kExitInputError;
  }

  // Registration (eq. 1), training samples (eq. 2), field-model fit and cross-validation.
  field::CalibrateOptions options;
  options.method = a.method;
  options.grid_spacing_mm = a.grid_spacing_mm;
  options.degree = a.degree;
  options.max_degree = a.max_degree;
  options.lambda = a.lambda;
  options.smoothing = a.smoothing;
  options.max_centres = a.max_centres;
  options.folds = a.folds;
  options.cv_block_mm = a.cv_block_mm;
  options.seed = a.seed;
  options.support_cell_mm = a.support_cell_mm;
  options.volume_margin_mm = a.volume_margin_mm;
  options.out_of_volume = *policy;
  options.robust = a.robust;
  options.orientation = !a.no_orientation;
  auto result = field::calibrate(*pairs, options);
  if (!result) {
    fmt::print(stderr, "error: {}: {}\n", a.pairs_path, result.error().message);
    return kExitInputError;
  }
  if (!result->registration_usable) {
    fmt::print(stderr, "error: {}: {}\n", a.pairs_path, result->degeneracy());
    return kExitNotUsable;
  }
  field::Calibration& cal = result->calibration;
  cal.em_device = a.em_device;
  cal.optical_device = a.optical_device;
  cal.created_utc = now_utc();
  cal.source = a.pairs_path;
  if (!a.handeye_path.empty()) {
    auto X = read_handeye_offset(a.handeye_path);
    if (!X) {
      fmt::print(stderr, "error: --handeye: {}\n", X.error().message);
      return kExitInputError;
    }
    cal.sensor_offsets.push_back({a.sensors.size() == 1 ? a.sensors[0] : std::string("sensor"), *X, "hand-eye",
                                  std::numeric_limits<double>::quiet_NaN()});
  }

  const field::Volume& v = cal.model->volume();
  fmt::print("pairs:             {} read from {}{}\n", pairs->size(), a.pairs_path,
             a.sensors.empty() ? "" : fmt::format(" (sensor {})", fmt::join(a.sensors, ", ")));
  fmt::print("registration:      {} (paper eq. 1), FRE RMS {:.3f} mm, max {:.3f} mm, {} rejected\n",
             cal.registration.method, cal.registration.fre_rms_mm, cal.registration.fre_max_mm,
             cal.registration.rejected.size());
  fmt::print("T_opt_em (row-major, mm):\n");
  print_matrix(cal.T_opt_em);
  fmt::print("model:             {} ({})\n", cal.method(), cal.fit.parameters.empty() ? "-" : cal.fit.parameters);
  fmt::print("orientation:       {}\n", cal.model->corrects_orientation() ? "corrected (rotation-vector field)"
                                                                           : "not corrected (no orientations given)");
  fmt::print("volume (EM, mm):   [{:.1f}, {:.1f}, {:.1f}] .. [{:.1f}, {:.1f}, {:.1f}], margin {} mm, outside: {}\n",
             v.min_mm.x(), v.min_mm.y(), v.min_mm.z(), v.max_mm.x(), v.max_mm.y(), v.max_mm.z(), a.volume_margin_mm,
             a.out_of_volume);
  if (!v.supported.empty()) {
    fmt::print("support:           {:.0f} % of the box's {:.0f} mm cells are within a cell of a sample (the rest is "
               "outside the volume)\n",
               100.0 * v.supported_share(), v.cell_mm);
  }
  fmt::print("fit residual:      RMS {}, max {}\n", fmt_mm(cal.fit.residual_rms_mm), fmt_mm(cal.fit.residual_max_mm));
  fmt::print("{}-fold CV:         RMS {}, p95 {}, max {} ({}{})\n", cal.fit.folds, fmt_mm(cal.fit.cv_rms_mm),
             fmt_mm(cal.fit.cv_p95_mm), fmt_mm(cal.fit.cv_max_mm),
             a.cv_block_mm > 0.0 ? fmt::format("{:g} mm cubes held out", a.cv_block_mm) : "single samples held out",
             (a.method == "nearest" || a.method == "trilinear") ? "; held-out nodes filled from neighbours" : "");
  if (!cal.local_error.empty()) {
    const field::LocalErrorMap& m = cal.local_error;
    fmt::print("local error:       held-out p{:.0f} per {:g} mm cell {} .. {} over {} cells (the EM bound uses it where "
               "the tool is)\n",
               100.0 * m.quantile, m.cell_mm, fmt_mm(m.min_mm()),
               fmt_mm(m.max_mm()), m.error_mm.size());
  }
  fmt::print("rotation:          fit RMS {}, CV RMS {}\n", fmt_deg(cal.fit.rotation_residual_rms_deg),
             fmt_deg(cal.fit.rotation_cv_rms_deg));
  fmt::print("coverage:          {:.0f} % of a 5x5x5 subdivision of the volume holds a sample\n",
             100.0 * cal.fit.coverage);
  if (!result->usable()) {
    fmt::print(stderr, "error: {}; no calibration written\n", result->degeneracy());
    return kExitNotUsable;
  }
  if (auto w = field::write_calibration_file(a.out_path, cal); !w) {
    fmt::print(stderr, "error: {}\n", w.error().message);
    return kExitInputError;
  }
  fmt::print("written:           {}\n", a.out_path);
  if (!a.report_path.empty()) {
    auto j = field::calibration_to_json(cal);
    if (!j) {
      fmt::print(stderr, "error: {}\n", j.error().message);
      return kExitInputError;
    }
    j->erase("model");  // the report is the figures, not the parameters
    if (auto w = write_json_file(a.report_path, *j); !w) {
      fmt::print(stderr, "error: {}\n", w.error().message);
      return kExitInputError;
    }
  }
  return kExitOk;
}

}  // namespace

void add_calibrate_command(CLI::App& app, int& exit_code) {
  auto a = std::make_shared<CalibrateArgs>();
  CLI::App* cmd = app.add_subcommand(
      "calibrate", "EM-to-optical registration (eq. 1) and a static field model (eqs. 2-3) from calibration pairs");
  cmd->add_option("--pairs", a->pairs_path,
                  "CSV with em_x,em_y,em_z,opt_x,opt_y,opt_z (mm) [+ em_q*, opt_q*, sensor]")
      ->required();
  cmd->add_option("--method", a->method, "Field model: nearest (paper), trilinear (paper, interpolated), poly, rbf")
      ->required()
      ->check(CLI::IsMember({"nearest", "trilinear", "poly", "rbf"}));
  cmd->add_option("--out", a->out_path, "Calibration file to write (JSON)")->required();
  cmd->add_option("--report", a->report_path, "Also write the figures (no model parameters) as JSON");
  cmd->add_option("--sensor", a->sensors, "Use only rows of this sensor (repeatable; needs a 'sensor' column)");
  cmd->add_option("--from", a->t_from_s, "Use only rows with t >= this (s; needs a 't' column)");
  cmd->add_option("--to", a->t_to_s, "Use only rows with t <= this (s; needs a 't' column)");
  cmd->add_option("--handeye", a->handeye_path, "Store T_marker_sensor from this `hybridtrack handeye` report");
  cmd->add_option("--grid-spacing", a->grid_spacing_mm, "nearest/trilinear: lattice pitch in mm")
      ->check(positive_number());
  cmd->add_option("--degree", a->degree, "poly: total degree 0..10, or -1 to choose by cross-validation")
      ->check(CLI::Range(-1, field::kMaxPolynomialDegree));
  cmd->add_option("--max-degree", a->max_degree, "poly: highest degree tried by the selection")
      ->check(CLI::Range(1, field::kMaxPolynomialDegree));
  cmd->add_option("--lambda", a->lambda, "poly: relative ridge weight")->check(non_negative_number());
  cmd->add_option("--smoothing", a->smoothing, "rbf: smoothing weight")->check(non_negative_number());
  cmd->add_option("--max-centres", a->max_centres, "rbf: largest number of centres")->check(CLI::Range(4, 20000));
  cmd->add_option("--support-cell", a->support_cell_mm,
                  "poly/rbf: cell size of the volume's support mask in mm (0: the bounding box)")
      ->check(non_negative_number());
  cmd->add_option("--folds", a->folds, "k of the k-fold cross-validation")->check(CLI::Range(2, 100));
  cmd->add_option("--cv-block", a->cv_block_mm,
                  "Cross-validation holds out whole cubes of this size in mm (0: single samples)")
      ->check(non_negative_number());
  cmd->add_option("--seed", a->seed, "Seed of the fold shuffle");
  cmd->add_option("--volume-margin", a->volume_margin_mm, "Readings this close outside the volume's box count as inside (mm): the jitter of a reading at a face")
      ->check(non_negative_number());
  cmd->add_option("--out-of-volume", a->out_of_volume, "Readings outside the volume: pass (uncorrected) or drop")
      ->check(CLI::IsMember({"pass", "drop"}));
  cmd->add_option("--em-device", a->em_device, "Name of the EM tracker this calibration is for");
  cmd->add_option("--optical-device", a->optical_device, "Name of the optical tracker");
  cmd->add_flag("--robust", a->robust, "Reject outlier pairs in the registration (and leave them out of the fit)");
  cmd->add_flag("--no-orientation", a->no_orientation, "Do not fit the orientation correction");
  cmd->callback([a, &exit_code] { exit_code = run_calibrate(*a); });
}

}  // namespace hybridtrack::app
