#include "hybridtrack/registration/offset_search.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <random>

namespace hybridtrack::registration {
namespace {

Result<std::vector<Eigen::Vector3d>> targets_in_opt(std::span<const Pose> T_opt_marker,
                                                    std::span<const Eigen::Vector3d> p_em, const Pose& T_opt_em) {
  if (T_opt_marker.size() != p_em.size()) {
    return fail(ErrorCode::InvalidArgument, fmt::format("offset calibration needs paired data: {} marker poses, {} "
                                                        "EM positions",
                                                        T_opt_marker.size(), p_em.size()));
  }
  if (p_em.empty()) return fail(ErrorCode::InvalidArgument, "offset calibration needs at least 1 pose, got 0");
  std::vector<Eigen::Vector3d> q;
  q.reserve(p_em.size());
  for (std::size_t i = 0; i < p_em.size(); ++i) {
    if (!p_em[i].allFinite()) {
      return fail(ErrorCode::InvalidArgument, fmt::format("EM position {} has a NaN or Inf entry", i));
    }
    q.push_back(T_opt_em * p_em[i]);
  }
  return q;
}

/// f(o) = sum_i |T_opt_marker,i o - q_i|^2 (mm^2): one evaluation of the Monte-Carlo search.
double cost(std::span<const Pose> T_opt_marker, std::span<const Eigen::Vector3d> q, const Eigen::Vector3d& o) {
  double c = 0.0;
  for (std::size_t i = 0; i < q.size(); ++i) c += (T_opt_marker[i] * o - q[i]).squaredNorm();
  return c;
}

OffsetSearchReport report_for(std::span<const Pose> T_opt_marker, std::span<const Eigen::Vector3d> q,
                              const Eigen::Vector3d& o) {
  OffsetSearchReport r;
  r.p_sensor_in_marker = o;
  r.pose_count = q.size();
  r.residuals_mm.resize(q.size());
  double sum_sq = 0.0;
  for (std::size_t i = 0; i < q.size(); ++i) {
    r.residuals_mm[i] = (T_opt_marker[i] * o - q[i]).norm();
    sum_sq += r.residuals_mm[i] * r.residuals_mm[i];
    r.max_mm = std::max(r.max_mm, r.residuals_mm[i]);
  }
  r.rms_mm = std::sqrt(sum_sq / static_cast<double>(q.size()));
  return r;
}

}  // namespace

std::string OffsetSearchReport::degeneracy() const {
  if (!p_sensor_in_marker.allFinite() || !std::isfinite(rms_mm)) return "offset is not finite";
  if (reached_box_edge) {
    return fmt::format(
        "the search ran into a face of its cube (final half-width {:.3g} mm): the minimum may lie "
        "outside it; widen initial_half_width_mm or improve initial_offset_mm",
        final_half_width_mm);
  }
  return {};
}

bool OffsetSearchReport::usable() const {
  return degeneracy().empty();
}

Result<OffsetSearchReport> search_offset_monte_carlo(std::span<const Pose> T_opt_marker,
                                                     std::span<const Eigen::Vector3d> p_em, const Pose& T_opt_em,
                                                     const OffsetSearchOptions& options) {
  auto q = targets_in_opt(T_opt_marker, p_em, T_opt_em);
  if (!q) return std::unexpected(q.error());
  if (!options.initial_offset_mm.allFinite()) {
    return fail(ErrorCode::InvalidArgument, "initial offset has a NaN or Inf entry");
  }
  if (!(options.initial_half_width_mm > 0.0) || !std::isfinite(options.initial_half_width_mm)) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("initial_half_width_mm must be positive, got {}", options.initial_half_width_mm));
  }
  if (!(options.shrink > 0.0 && options.shrink < 1.0)) {
    return fail(ErrorCode::InvalidArgument, fmt::format("shrink must lie in (0, 1), got {}", options.shrink));
  }
  if (options.rounds == 0 || options.evaluations < options.rounds) {
    return fail(ErrorCode::InvalidArgument, fmt::format("budget of {} evaluations is smaller than the {} rounds",
                                                        options.evaluations, options.rounds));
  }

  std::mt19937_64 rng(options.seed);
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  Eigen::Vector3d best = options.initial_offset_mm;
  double best_cost = cost(T_opt_marker, *q, best);
  std::size_t used = 1;
  bool edge = false;
  double half_width = options.initial_half_width_mm;
  const std::size_t per_round = options.evaluations / options.rounds;
  const std::size_t first_extra = options.evaluations - per_round * options.rounds;
  for (std::size_t round = 0; round < options.rounds; ++round) {
    if (round > 0) half_width *= options.shrink;
    const Eigen::Vector3d centre = best;
    // The initial-guess evaluation comes out of the first round's share.
    const std::size_t samples = round == 0 ? per_round + first_extra - 1 : per_round;
    Eigen::Vector3d round_best = centre;
    double round_best_cost = best_cost;
    bool improved = false;
    for (std::size_t s = 0; s < samples; ++s) {
      const Eigen::Vector3d u(unit(rng), unit(rng), unit(rng));
      const Eigen::Vector3d o = centre + half_width * u;
      const double c = cost(T_opt_marker, *q, o);
      ++used;
      if (c < round_best_cost) {
        round_best_cost = c;
        round_best = o;
        improved = true;
      }
    }
    if (improved) {
      const double from_face = half_width - (round_best - centre).cwiseAbs().maxCoeff();
      if (from_face < options.edge_fraction * half_width) edge = true;
      best = round_best;
      best_cost = round_best_cost;
    }
  }
  OffsetSearchReport report = report_for(T_opt_marker, *q, best);
  report.evaluations = used;
  report.final_half_width_mm = half_width;
  report.reached_box_edge = edge;
  return report;
}

Result<OffsetSearchReport> solve_offset_least_squares(std::span<const Pose> T_opt_marker,
                                                      std::span<const Eigen::Vector3d> p_em, const Pose& T_opt_em) {
  auto q = targets_in_opt(T_opt_marker, p_em, T_opt_em);
  if (!q) return std::unexpected(q.error());
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  for (std::size_t i = 0; i < q->size(); ++i) {
    sum += T_opt_marker[i].rotation().conjugate() * ((*q)[i] - T_opt_marker[i].translation());
  }
  return report_for(T_opt_marker, *q, sum / static_cast<double>(q->size()));
}

}  // namespace hybridtrack::registration
