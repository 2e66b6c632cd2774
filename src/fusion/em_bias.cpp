#include "hybridtrack/fusion/em_bias.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <utility>

namespace hybridtrack::fusion {
namespace {

/// The residual the locally rigid model (b at the anchor a, rotation B = exp(b_r)) predicts
/// at EM position p: b + (B - I)(p - a) (mm).
Eigen::Vector3d locally_rigid_residual(const Eigen::Vector3d& b_p, const Eigen::Vector3d& b_r,
                                       const Eigen::Vector3d& anchor, const Eigen::Vector3d& p) {
  return b_p + (quaternion_exp(b_r) * (p - anchor) - (p - anchor));
}

}  // namespace

Result<void> validate(const EmBiasOptions& o) {
  for (const auto& [v, name] :
       {std::pair{o.time_constant_s, "time_constant_s"}, std::pair{o.bound_sigmas, "bound_sigmas"},
        std::pair{o.jump_sigmas, "jump_sigmas"}, std::pair{o.calm_sigmas, "calm_sigmas"}, std::pair{o.settle_s, "settle_s"},
        std::pair{o.drift_mm_s, "drift_mm_s"}, std::pair{o.gradient, "gradient"},
        std::pair{o.length_scale_mm, "length_scale_mm"}, std::pair{o.gradient_baseline_mm, "gradient_baseline_mm"},
        std::pair{o.gradient_sigmas, "gradient_sigmas"}, std::pair{o.gradient_window_s, "gradient_window_s"}}) {
    if (!(std::isfinite(v) && v > 0.0)) {
      return fail(ErrorCode::InvalidArgument, fmt::format("bias {} {} is not finite and > 0", name, v));
    }
  }
  if (o.jump_count < 1) {
    return fail(ErrorCode::InvalidArgument, fmt::format("bias jump_count {} is not >= 1", o.jump_count));
  }
  return {};
}

void EmBiasTracker::reset() {
  *this = EmBiasTracker(options_);
}

void EmBiasTracker::distrust(double t_s) {
  if (last_t_s_ >= t_s) return;  // it has seen the field since
  abandon();
}

void EmBiasTracker::resettle(double t_s) {
  if (started_) change_seen_s_ = std::max(change_seen_s_, t_s);
}

void EmBiasTracker::abandon() {
  if (!started_) return;  // nothing held
  started_ = false;       // the next observation restarts it
  trusted_ = false;
  distrusted_ = true;
}

void EmBiasTracker::restart(double t_s, const Eigen::Vector3d& r_p, const Eigen::Vector3d& r_r) {
  started_ = true;
  trusted_ = false;
  settled_since_s_ = t_s;
  b_p_ = r_p;
  b_r_ = r_r;
  anchor_mm_ = p_last_mm_;
  ref_valid_ = false;
  slope_ = std::numeric_limits<double>::quiet_NaN();
  rate_mm_s_.setZero();
  last_innovation_sigmas_ = 0.0;
  var_mm2_ = 0.0;
  weight_sum_sq_ = 1.0;
  unusual_in_row_ = 0;
}

BiasObservation EmBiasTracker::observe(double t_s, const Pose& T_optical, const Pose& T_em, double sigma_optical_mm,
                                       double sigma_em_mm) {
  BiasObservation out;
  const Eigen::Vector3d r_p = T_optical.translation() - T_em.translation();
  const Eigen::Vector3d r_r = quaternion_log(T_optical.rotation() * T_em.rotation().conjugate());
  if (!r_p.allFinite() || !r_r.allFinite() || !std::isfinite(t_s)) return out;
  ++observations_;
  const double dt = std::max(0.0, t_s - last_t_s_);
  const bool first = !started_;
  last_t_s_ = t_s;
  p_last_mm_ = T_em.translation();
  if (first) {
    restart(t_s, r_p, r_r);
    return out;
  }

  // The innovation against the residual the model predicts here, and the noise it should
  // have (at least the sensors' own).
  const Eigen::Vector3d d = r_p - predicted_residual(T_em.translation());
  const double noise2 = sigma_optical_mm * sigma_optical_mm + sigma_em_mm * sigma_em_mm;
  const double sigma2 = std::max(var_mm2_, noise2) * (1.0 + weight_sum_sq_);
  out.innovation_mm = d.norm();
  out.innovation_sigmas = out.innovation_mm / std::sqrt(sigma2);
  last_innovation_sigmas_ = out.innovation_sigmas;
  if (out.innovation_sigmas > options_.jump_sigmas) {
    // Unusual: kept out of the mean; a run of them is a jump.
    if (++unusual_in_row_ >= options_.jump_count) {
      ++jumps_;
      last_jump_s_ = t_s;
      out.jump = true;
      restart(t_s, r_p, r_r);
    }
    return out;
  }
  unusual_in_row_ = 0;
  const double alpha = -std::expm1(-dt / options_.time_constant_s);
  const Eigen::Vector3d b_before = b_p_;
  b_p_ += alpha * (r_p - b_p_);
  b_r_ += alpha * (r_r - b_r_);
  anchor_mm_ += alpha * (T_em.translation() - anchor_mm_);
  var_mm2_ = (1.0 - alpha) * (var_mm2_ + alpha * d.squaredNorm() / 3.0);
  weight_sum_sq_ = (1.0 - alpha) * (1.0 - alpha) * weight_sum_sq_ + alpha * alpha;
  if (dt > 0.0) rate_mm_s_ += alpha * ((b_p_ - b_before) / dt - rate_mm_s_);
  if (!trusted_ && t_s - settled_since_s_ >= options_.settle_s) {
    trusted_ = true;
    distrusted_ = false;
  }
  measure_slope(t_s, T_em.translation());
  return out;
}

void EmBiasTracker::measure_slope(double t_s, const Eigen::Vector3d& p) {
  if (ref_valid_ && t_s - ref_t_s_ <= options_.gradient_window_s) {
    const double moved = (p - ref_p_mm_).norm();
    if (moved < options_.gradient_baseline_mm) return;
    const double s = (locally_rigid_residual(b_p_, b_r_, anchor_mm_, p) - locally_rigid_residual(ref_b_p_, ref_b_r_, ref_anchor_mm_, p)).norm() / moved;
    slope_ = std::isnan(slope_) || s > slope_ ? s : slope_ + 0.5 * (s - slope_);
  }
  ref_valid_ = true;
  ref_t_s_ = t_s;
  ref_p_mm_ = p;
  ref_b_p_ = b_p_;
  ref_b_r_ = b_r_;
  ref_anchor_mm_ = anchor_mm_;
}

Eigen::Vector3d EmBiasTracker::predicted_residual(const Eigen::Vector3d& p_em_mm) const {
  return locally_rigid_residual(b_p_, b_r_, anchor_mm_, p_em_mm);
}

Pose EmBiasTracker::apply(const Pose& T_em) const {
  if (!started_) return T_em;
  const Eigen::Vector3d p = T_em.translation();
  auto pose = Pose::from_quaternion((quaternion_exp(b_r_) * T_em.rotation()).normalized(), p + predicted_residual(p));
  return pose ? *pose : T_em;
}

double EmBiasTracker::bound_mm(double t_s, const Eigen::Vector3d& p_em_mm) const {
  if (!trusted_) return std::numeric_limits<double>::infinity();
  const double sigma_b = std::sqrt(var_mm2_ * weight_sum_sq_);
  const double held_s = std::max(0.0, t_s - last_t_s_);
  const double moved_mm = (p_em_mm - p_last_mm_).norm();
  const double slope =
      std::isnan(slope_) ? b_p_.norm() / options_.length_scale_mm : options_.gradient_sigmas * slope_;
  return options_.bound_sigmas * sigma_b + rate_mm_s_.norm() * options_.time_constant_s +
         options_.drift_mm_s * held_s + (options_.gradient + slope) * moved_mm;
}

}  // namespace hybridtrack::fusion
