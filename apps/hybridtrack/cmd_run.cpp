// `hybridtrack run`: the main job. Until the simulated operating room and the fusion
// engine exist, it runs the registration demo: the paper's 5 x 5 x 5 calibration grid
// (50 mm, 200 mm cube) seen by a noisy EM and a noisy optical tracker, registered by SVD
// (paper eq. 1), with the predicted TRE checked against the true TRE at held-out points,
// followed by a pivot calibration of a simulated stylus.
#include <cstdint>
#include <random>
#include <string>
#include <vector>

#include <fmt/core.h>

#include "commands.hpp"
#include "hybridtrack/registration/pivot_calibration.hpp"
#include "hybridtrack/registration/point_registration.hpp"

namespace hybridtrack::app {
namespace {

struct RunArgs {
  std::uint64_t seed = 1;
  double em_noise_mm = 0.5;
  double optical_noise_mm = 0.3;
};

Eigen::Vector3d gaussian3(std::mt19937_64& rng, double sigma) {
  std::normal_distribution<double> n(0.0, sigma);
  return {n(rng), n(rng), n(rng)};
}

int run_demo(const RunArgs& args) {
  std::mt19937_64 rng(args.seed);
  // Ground truth: EM emitter frame in the optical camera frame (mm).
  const Pose T_opt_em = *Pose::from_rotation_vector(Eigen::Vector3d(0.1, -0.4, 0.25), Eigen::Vector3d(150, -80, -1200));
  std::vector<Eigen::Vector3d> p_em, p_opt;
  for (int i = 0; i < 5; ++i)
    for (int j = 0; j < 5; ++j)
      for (int k = 0; k < 5; ++k) {
        const Eigen::Vector3d node(-100.0 + 50.0 * i, -100.0 + 50.0 * j, 150.0 + 50.0 * k);
        p_em.push_back(node + gaussian3(rng, args.em_noise_mm / std::sqrt(3.0)));
        p_opt.push_back(T_opt_em * node + gaussian3(rng, args.optical_noise_mm / std::sqrt(3.0)));
      }
  auto reg = registration::register_points(p_em, p_opt);
  if (!reg) {
    fmt::print(stderr, "error: {}\n", reg.error().message);
    return kExitInputError;
  }
  const double fle = reg->estimated_fle_rms_mm();
  double sum_sq = 0.0, sum_pred_sq = 0.0;
  constexpr int kTargets = 1000;
  std::uniform_real_distribution<double> u(-100.0, 100.0);
  for (int i = 0; i < kTargets; ++i) {
    const Eigen::Vector3d target(u(rng), u(rng), 250.0 + u(rng));
    sum_sq += ((reg->T_fixed_moving * target) - (T_opt_em * target)).squaredNorm();
    const double pred = reg->predicted_tre_mm(target, fle);
    sum_pred_sq += pred * pred;
  }
  fmt::print("hybridtrack run: registration demo (the live hybrid tracker is not built yet)\n");
  fmt::print("EM-to-optical registration, paper eq. 1, 125 grid nodes (50 mm, 200 mm cube), seed {}:\n", args.seed);
  fmt::print("  FRE (RMS)                 {:.3f} mm\n", reg->fre_rms_mm);
  fmt::print("  FLE estimated from FRE    {:.3f} mm (true {:.3f} mm)\n", fle,
             std::hypot(args.em_noise_mm, args.optical_noise_mm));
  fmt::print("  TRE over the cube: true   {:.3f} mm RMS, predicted (Fitzpatrick 1998) {:.3f} mm RMS\n",
             std::sqrt(sum_sq / kTargets), std::sqrt(sum_pred_sq / kTargets));
  fmt::print("  rotation error            {:.4f} deg\n", rotation_distance_deg(reg->T_fixed_moving, T_opt_em));

  // Pivot: a stylus with its tip 160 mm along its axis, swept +-35 deg about the divot.
  const Eigen::Vector3d p_tip_in_tool(2.0, -1.0, 160.0);
  const Eigen::Vector3d p_pivot_in_tracker(20.0, 40.0, -1100.0);
  std::vector<Pose> poses;
  std::uniform_real_distribution<double> angle(-deg_to_rad(35.0), deg_to_rad(35.0));
  for (int i = 0; i < 400; ++i) {
    const Pose R = *Pose::from_rotation_vector(Eigen::Vector3d(angle(rng), angle(rng), 3.0 * angle(rng)),
                                               Eigen::Vector3d::Zero());
    const Eigen::Vector3d t = p_pivot_in_tracker - R.rotation() * p_tip_in_tool + gaussian3(rng, 0.2);
    poses.push_back(*Pose::from_quaternion(R.rotation(), t));
  }
  auto pivot = registration::calibrate_pivot(poses);
  if (!pivot) {
    fmt::print(stderr, "error: {}\n", pivot.error().message);
    return kExitInputError;
  }
  fmt::print("Pivot calibration of a simulated stylus (400 poses, +-35 deg):\n");
  fmt::print("  tip error                 {:.3f} mm (predicted 1-sigma, 3-D: {:.3f} mm)\n",
             (pivot->p_tip_in_tool - p_tip_in_tool).norm(), pivot->tip_sd_mm.norm());
  fmt::print("  tip residual              RMS {:.3f} mm, max {:.3f} mm, condition {:.2f}\n", pivot->rms_mm,
             pivot->max_mm, pivot->condition_number);
  return reg->usable() && pivot->usable() ? kExitOk : kExitNotUsable;
}

}  // namespace

void add_run_command(CLI::App& app, int& exit_code) {
  auto args = std::make_shared<RunArgs>();
  CLI::App* cmd = app.add_subcommand("run", "Run the main job (for now: the registration demo on synthetic data)");
  cmd->add_option("--seed", args->seed, "Seed of the synthetic data");
  cmd->add_option("--em-noise", args->em_noise_mm, "EM position noise, RMS 3-D (mm)")->check(non_negative_number());
  cmd->add_option("--optical-noise", args->optical_noise_mm, "Optical position noise, RMS 3-D (mm)")
      ->check(non_negative_number());
  cmd->callback([args, &exit_code] { exit_code = run_demo(*args); });
}

}  // namespace hybridtrack::app
