// `hybridtrack evaluate`: the accuracy of a calibration on test pairs that were not used
// to make it: uncorrected (eq. 1 only) and corrected (eq. 3) errors side by side, as in the
// paper's Table 1 (|dx|, |dy|, |dz| and euclidean, optical frame), plus orientation.
#include <cmath>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include <fmt/core.h>
#include <fmt/ranges.h>

#include "commands.hpp"
#include "hybridtrack/core/statistics.hpp"
#include "hybridtrack/core/tracking_status.hpp"
#include "hybridtrack/field/calibration_file.hpp"
#include "hybridtrack/field/em_corrector.hpp"
#include "hybridtrack/io/calibration_csv.hpp"
#include "json_output.hpp"

namespace hybridtrack::app {
namespace {

struct EvaluateArgs {
  std::string calibration_path;
  std::string pairs_path;
  std::string out_path;
  std::vector<std::string> sensors;
  double t_from_s = -std::numeric_limits<double>::infinity();
  double t_to_s = std::numeric_limits<double>::infinity();
};

/// Errors of one set of positions against the references (optical frame).
struct ErrorSet {
  std::vector<double> euclidean, dx, dy, dz, angle_deg;

  void add(const Eigen::Vector3d& p, const Eigen::Vector3d& ref) {
    const Eigen::Vector3d d = p - ref;
    euclidean.push_back(d.norm());
    dx.push_back(std::abs(d.x()));
    dy.push_back(std::abs(d.y()));
    dz.push_back(std::abs(d.z()));
  }
};

nlohmann::json summary_json(const Summary& s) {
  const auto v = finite_or_null;
  return {{"count", s.count}, {"mean", v(s.mean)}, {"sd", v(s.sd)}, {"median", v(s.median)},
          {"p95", v(s.p95)},  {"max", v(s.max)}};
}

nlohmann::json set_json(const ErrorSet& e) {
  const Summary eu = summarize(e.euclidean);
  const Summary x = summarize(e.dx), y = summarize(e.dy), z = summarize(e.dz);
  const Summary a = summarize(e.angle_deg);
  const auto v = finite_or_null;
  return {{"euclidean_mean_mm", v(eu.mean)},   {"euclidean_sd_mm", v(eu.sd)},    {"euclidean_median_mm", v(eu.median)},
          {"euclidean_p95_mm", v(eu.p95)},     {"euclidean_max_mm", v(eu.max)},  {"dx_mean_mm", v(x.mean)},
          {"dx_sd_mm", v(x.sd)},               {"dy_mean_mm", v(y.mean)},        {"dy_sd_mm", v(y.sd)},
          {"dz_mean_mm", v(z.mean)},           {"dz_sd_mm", v(z.sd)},            {"orientation_mean_deg", v(a.mean)},
          {"orientation_sd_deg", v(a.sd)},     {"orientation_p95_deg", v(a.p95)}, {"count", eu.count},
          {"euclidean", summary_json(eu)},     {"orientation", summary_json(a)}};
}

void print_row(std::string_view name, const ErrorSet& e) {
  const Summary eu = summarize(e.euclidean);
  const Summary x = summarize(e.dx), y = summarize(e.dy), z = summarize(e.dz);
  const Summary a = summarize(e.angle_deg);
  fmt::print("{:<12} {:>5.2f} ± {:<4.2f} {:>5.2f} ± {:<4.2f} {:>5.2f} ± {:<4.2f} {:>5.2f} ± {:<4.2f} {:>6.2f} {:>6.2f}",
             name, x.mean, x.sd, y.mean, y.sd, z.mean, z.sd, eu.mean, eu.sd, eu.p95, eu.max);
  if (a.count > 0) fmt::print("   {:>5.2f} ± {:<4.2f}", a.mean, a.sd);
  fmt::print("\n");
}

double angle_deg(const Eigen::Quaterniond& a, const Eigen::Quaterniond& b) {
  return rad_to_deg(a.angularDistance(b));
}

int run_evaluate(const EvaluateArgs& a) {
  auto cal = field::read_calibration_file(a.calibration_path);
  if (!cal) {
    fmt::print(stderr, "error: {}\n", cal.error().message);
    return kExitInputError;
  }
  auto pairs = io::read_calibration_pairs(a.pairs_path, {a.sensors, a.t_from_s, a.t_to_s});
  if (!pairs) {
    fmt::print(stderr, "error: {}\n", pairs.error().message);
    return kExitInputError;
  }
  const field::EmCorrector corrector(*cal);
  const bool with_q = pairs->has_orientation();
  ErrorSet uncorrected, corrected;
  std::size_t outside = 0;
  for (std::size_t i = 0; i < pairs->size(); ++i) {
    const field::CorrectedReading r = corrector.correct(pairs->p_em[i], with_q ? &pairs->q_em[i] : nullptr);
    if (r.status != TrackingStatus::Ok) {
      ++outside;  // compared only where the calibration claims to correct
      continue;
    }
    uncorrected.add(cal->T_opt_em * pairs->p_em[i], pairs->p_opt[i]);
    corrected.add(r.p_opt_mm, pairs->p_opt[i]);
    if (with_q) {
      uncorrected.angle_deg.push_back(angle_deg(cal->T_opt_em.rotation() * pairs->q_em[i], pairs->q_opt[i]));
      corrected.angle_deg.push_back(angle_deg(r.q_opt_sensor, pairs->q_opt[i]));
    }
  }
  fmt::print("calibration: {} ({} model, {})\n", a.calibration_path, cal->method(), cal->fit.parameters);
  fmt::print("test pairs:  {} from {}{}; {} inside the calibrated volume, {} outside (not compared)\n", pairs->size(),
             a.pairs_path, a.sensors.empty() ? "" : fmt::format(" (sensor {})", fmt::join(a.sensors, ", ")),
             uncorrected.euclidean.size(), outside);
  fmt::print("{:<12} {:>11} {:>11} {:>11} {:>11} {:>6} {:>6}{}\n", "mm", "|dx|", "|dy|", "|dz|", "euclidean", "p95",
             "max", with_q ? "   orientation (deg)" : "");
  print_row("uncorrected", uncorrected);
  print_row(std::string("corrected"), corrected);
  if (with_q && cal->model && !cal->model->corrects_orientation()) {
    fmt::print("note: this model does not correct orientation; the corrected orientation is the registered one\n");
  }
  nlohmann::json j{{"calibration", a.calibration_path},
                   {"method", std::string(cal->method())},
                   {"parameters", cal->fit.parameters},
                   {"pairs", pairs->size()},
                   {"inside", uncorrected.euclidean.size()},
                   {"out_of_volume", outside},
                   {"orientation_corrected", cal->model != nullptr && cal->model->corrects_orientation()},
                   {"uncorrected", set_json(uncorrected)},
                   {"corrected", set_json(corrected)}};
  if (!a.out_path.empty()) {
    if (auto w = write_json_file(a.out_path, j); !w) {
      fmt::print(stderr, "error: {}\n", w.error().message);
      return kExitInputError;
    }
  }
  if (uncorrected.euclidean.empty()) {
    fmt::print(stderr, "error: no test pair lies inside the calibrated volume\n");
    return kExitNotUsable;
  }
  return kExitOk;
}

}  // namespace

void add_evaluate_command(CLI::App& app, int& exit_code) {
  auto a = std::make_shared<EvaluateArgs>();
  CLI::App* cmd = app.add_subcommand(
      "evaluate", "Accuracy of a calibration on held-out test pairs, uncorrected and corrected side by side");
  cmd->add_option("--calibration", a->calibration_path, "Calibration file from `hybridtrack calibrate`")->required();
  cmd->add_option("--pairs", a->pairs_path, "Test pairs CSV (the calibrate format), not used for the calibration")
      ->required();
  cmd->add_option("--sensor", a->sensors, "Use only rows of this sensor (repeatable)");
  cmd->add_option("--from", a->t_from_s, "Use only rows with t >= this (s; needs a 't' column)");
  cmd->add_option("--to", a->t_to_s, "Use only rows with t <= this (s; needs a 't' column)");
  cmd->add_option("--out", a->out_path, "Write the figures as JSON to this file");
  cmd->callback([a, &exit_code] { exit_code = run_evaluate(*a); });
}

}  // namespace hybridtrack::app
