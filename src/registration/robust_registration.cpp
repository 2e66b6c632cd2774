#include "hybridtrack/registration/robust_registration.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>

#include <fmt/format.h>

#include "robust_scale.hpp"

namespace hybridtrack::registration {
namespace {

struct Candidate {
  Pose T_fixed_moving;
  double median_norm = std::numeric_limits<double>::infinity();
};

std::size_t choose3(std::size_t n) { return n < 3 ? 0 : n * (n - 1) * (n - 2) / 6; }

/// Evaluates the rigid fit through pairs a, b, c; keeps it when its median residual is lower.
void try_subset(std::span<const Eigen::Vector3d> moving, std::span<const Eigen::Vector3d> fixed,
                const std::array<std::size_t, 3>& idx, double min_relative_spread, Candidate& best,
                std::vector<double>& norms, std::vector<double>& scratch) {
  const std::array<Eigen::Vector3d, 3> m{moving[idx[0]], moving[idx[1]], moving[idx[2]]};
  const std::array<Eigen::Vector3d, 3> f{fixed[idx[0]], fixed[idx[1]], fixed[idx[2]]};
  RegistrationOptions options;
  options.min_relative_spread = std::max(min_relative_spread, 1e-3);  // skip near-collinear triples
  const auto fit = register_points(m, f, options);
  if (!fit) return;
  const Eigen::Matrix3d R = fit->T_fixed_moving.rotation_matrix();
  const Eigen::Vector3d& t = fit->T_fixed_moving.translation();
  for (std::size_t i = 0; i < moving.size(); ++i) norms[i] = (fixed[i] - (R * moving[i] + t)).norm();
  const double med = detail::median(norms, scratch);
  if (med < best.median_norm) best = Candidate{fit->T_fixed_moving, med};
}

}  // namespace

bool RobustRegistrationReport::usable() const {
  return fit.usable() && 2 * rejected.size() < residuals_mm.size();
}

Result<RobustRegistrationReport> register_points_robust(std::span<const Eigen::Vector3d> moving,
                                                        std::span<const Eigen::Vector3d> fixed,
                                                        const RobustRegistrationOptions& options) {
  // The plain fit checks counts, finiteness and spread of the whole set first.
  RegistrationOptions plain;
  plain.min_relative_spread = options.min_relative_spread;
  if (auto all = register_points(moving, fixed, plain); !all) return std::unexpected(all.error());
  const std::size_t n = moving.size();

  Candidate best;
  std::vector<double> norms(n);
  std::vector<double> scratch;
  std::size_t trials = 0;
  if (choose3(n) <= options.max_trials) {
    for (std::size_t a = 0; a < n; ++a)
      for (std::size_t b = a + 1; b < n; ++b)
        for (std::size_t c = b + 1; c < n; ++c, ++trials)
          try_subset(moving, fixed, {a, b, c}, options.min_relative_spread, best, norms, scratch);
  } else {
    std::mt19937_64 rng(options.seed);
    for (; trials < options.max_trials; ++trials) {
      try_subset(moving, fixed, detail::draw_distinct<3>(n, rng), options.min_relative_spread, best, norms,
                 scratch);
    }
  }
  if (!std::isfinite(best.median_norm)) {
    return fail(ErrorCode::Degenerate,
                fmt::format("no non-collinear 3-point subset among {} pairs in {} trials", n, trials));
  }

  const auto threshold_for = [&](double sigma) {
    if (options.inlier_threshold_mm > 0.0) return options.inlier_threshold_mm;
    return std::max(options.min_threshold_mm, options.cutoff_sigma * sigma);
  };
  double sigma = detail::sigma_from_median_norm(best.median_norm, n, 6);
  double threshold = threshold_for(sigma);
  std::vector<double> residuals = registration_residuals(moving, fixed, best.T_fixed_moving);
  std::vector<std::size_t> inliers;
  RegistrationReport fit;
  for (int iteration = 0; iteration < 20; ++iteration) {
    std::vector<std::size_t> next;
    for (std::size_t i = 0; i < n; ++i)
      if (residuals[i] <= threshold) next.push_back(i);
    if (next == inliers) break;
    inliers = std::move(next);
    std::vector<Eigen::Vector3d> m, f;
    for (const std::size_t i : inliers) {
      m.push_back(moving[i]);
      f.push_back(fixed[i]);
    }
    auto refit = register_points(m, f, plain);
    if (!refit) {
      return fail(ErrorCode::Degenerate, fmt::format("the {} inliers (threshold {:.3g} mm) do not determine a "
                                                     "registration: {}",
                                                     inliers.size(), threshold, refit.error().message));
    }
    fit = std::move(*refit);
    residuals = registration_residuals(moving, fixed, fit.T_fixed_moving);
    sigma = detail::sigma_from_rms_norm(fit.fre_rms_mm, inliers.size(), 6);
    threshold = threshold_for(sigma);
  }

  RobustRegistrationReport report;
  report.fit = std::move(fit);
  report.residuals_mm = std::move(residuals);
  for (std::size_t i = 0, k = 0; i < n; ++i) {
    if (k < inliers.size() && inliers[k] == i) {
      ++k;
    } else {
      report.rejected.push_back(i);
    }
  }
  report.inlier_threshold_mm = threshold;
  report.robust_sigma_mm = sigma;
  report.trials = trials;
  return report;
}

}  // namespace hybridtrack::registration
