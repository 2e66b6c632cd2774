#include "hybridtrack/fusion/pose_filter.hpp"

#include <fmt/format.h>

#include <cmath>
#include <limits>

#include "hybridtrack/core/numbers.hpp"

namespace hybridtrack::fusion {
namespace {

/// Per-axis covariance of (x, dx/dt) after dt (s) of the constant-velocity model with white
/// second-derivative noise of spectral density `psd`.
Eigen::Matrix2d propagate(const Eigen::Matrix2d& P, double dt, double psd) {
  Eigen::Matrix2d F;
  F << 1.0, dt, 0.0, 1.0;
  Eigen::Matrix2d Q;
  Q << dt * dt * dt / 3.0, dt * dt / 2.0, dt * dt / 2.0, dt;
  return F * P * F.transpose() + psd * Q;
}

/// Joseph-form covariance update for H (1x2) with measurement variance r.
Eigen::Matrix2d joseph(const Eigen::Matrix2d& P, const Eigen::Vector2d& h, const Eigen::Vector2d& k, double r) {
  const Eigen::Matrix2d A = Eigen::Matrix2d::Identity() - k * h.transpose();
  return A * P * A.transpose() + r * k * k.transpose();
}

}  // namespace

Result<void> validate(const PoseFilterOptions& o) {
  const auto check = [](double v, const char* name) -> Result<void> {
    if (std::isfinite(v) && v > 0.0) return {};
    return fail(ErrorCode::InvalidArgument, fmt::format("{} {} is not finite and > 0", name, v));
  };
  for (const auto& [v, name] : {std::pair{o.accel_psd_mm2_s3, "accel_psd_mm2_s3"},
                                std::pair{o.angular_accel_psd_rad2_s3, "angular_accel_psd_rad2_s3"},
                                std::pair{o.initial_velocity_sigma_mm_s, "initial_velocity_sigma_mm_s"},
                                std::pair{o.initial_angular_velocity_sigma_rad_s, "initial_angular_velocity_sigma_rad_s"},
                                std::pair{o.max_lag_s, "max_lag_s"}}) {
    if (auto r = check(v, name); !r) return r;
  }
  return {};
}

void PoseFilter::predict(double t_s) {
  if (!state_.initialised || !(t_s > state_.t_s)) return;
  const double dt = t_s - state_.t_s;
  state_.p_mm += dt * state_.v_mm_s;
  state_.q = (quaternion_exp(dt * state_.w_rad_s) * state_.q).normalized();
  state_.P_position = propagate(state_.P_position, dt, options_.accel_psd_mm2_s3);
  state_.P_rotation = propagate(state_.P_rotation, dt, options_.angular_accel_psd_rad2_s3);
  state_.t_s = t_s;
}

PoseFilter::Innovation PoseFilter::innovation(double t_s, const Pose& T, double sigma_mm, double sigma_rad) const {
  // Called with t_s <= state_.t_s: the measurement observes the state L seconds back.
  const double lag = state_.t_s - t_s;
  Innovation in;
  in.h = Eigen::Vector2d(1.0, -lag);
  const Eigen::Vector3d p_then = state_.p_mm - lag * state_.v_mm_s;
  const Eigen::Quaterniond q_then = quaternion_exp(-lag * state_.w_rad_s) * state_.q;
  in.y_p = T.translation() - p_then;
  in.y_r = quaternion_log(T.rotation() * q_then.conjugate());
  const double lag3 = lag * lag * lag / 3.0;
  in.s_p = in.h.dot(state_.P_position * in.h) + sigma_mm * sigma_mm + options_.accel_psd_mm2_s3 * lag3;
  in.s_r = in.h.dot(state_.P_rotation * in.h) + sigma_rad * sigma_rad + options_.angular_accel_psd_rad2_s3 * lag3;
  return in;
}

FilterUpdate PoseFilter::test(double t_s, const Pose& T, double sigma_mm, double sigma_rad) const {
  FilterUpdate out;
  if (!state_.initialised || !T.translation().allFinite() || !(sigma_mm > 0.0) || !(sigma_rad > 0.0)) return out;
  if (state_.t_s - t_s > options_.max_lag_s) return out;
  PoseFilter moved = *this;
  moved.predict(t_s);
  const Innovation in = moved.innovation(t_s, T, sigma_mm, sigma_rad);
  out.applied = true;
  out.nis = in.y_p.squaredNorm() / in.s_p + in.y_r.squaredNorm() / in.s_r;
  out.innovation_mm = in.y_p.norm();
  out.innovation_rad = in.y_r.norm();
  return out;
}

FilterUpdate PoseFilter::update(double t_s, const Pose& T, double sigma_mm, double sigma_rad) {
  FilterUpdate out;
  if (!T.translation().allFinite() || !(sigma_mm > 0.0) || !(sigma_rad > 0.0) || !std::isfinite(t_s)) return out;
  if (!state_.initialised) {
    state_.initialised = true;
    state_.t_s = t_s;
    state_.p_mm = T.translation();
    state_.v_mm_s.setZero();
    state_.q = T.rotation();
    state_.w_rad_s.setZero();
    const double sv = options_.initial_velocity_sigma_mm_s, sw = options_.initial_angular_velocity_sigma_rad_s;
    state_.P_position << sigma_mm * sigma_mm, 0.0, 0.0, sv * sv;
    state_.P_rotation << sigma_rad * sigma_rad, 0.0, 0.0, sw * sw;
    out.applied = true;
    return out;
  }
  if (state_.t_s - t_s > options_.max_lag_s) return out;
  predict(t_s);
  const Innovation in = innovation(t_s, T, sigma_mm, sigma_rad);
  const Eigen::Vector2d k_p = state_.P_position * in.h / in.s_p;
  const Eigen::Vector2d k_r = state_.P_rotation * in.h / in.s_r;
  state_.p_mm += k_p(0) * in.y_p;
  state_.v_mm_s += k_p(1) * in.y_p;
  state_.q = (quaternion_exp(k_r(0) * in.y_r) * state_.q).normalized();
  state_.w_rad_s += k_r(1) * in.y_r;
  const double r_p = in.s_p - in.h.dot(state_.P_position * in.h);
  const double r_r = in.s_r - in.h.dot(state_.P_rotation * in.h);
  state_.P_position = joseph(state_.P_position, in.h, k_p, r_p);
  state_.P_rotation = joseph(state_.P_rotation, in.h, k_r, r_r);
  out.applied = true;
  out.nis = in.y_p.squaredNorm() / in.s_p + in.y_r.squaredNorm() / in.s_r;
  out.innovation_mm = in.y_p.norm();
  out.innovation_rad = in.y_r.norm();
  return out;
}

void PoseFilter::reanchor(double t_s, const Pose& T, double sigma_mm, double sigma_rad) {
  if (!state_.initialised) {
    (void)update(t_s, T, sigma_mm, sigma_rad);
    return;
  }
  if (!T.translation().allFinite() || !(sigma_mm > 0.0) || !(sigma_rad > 0.0) || !std::isfinite(t_s)) return;
  predict(t_s);
  state_.p_mm = T.translation();
  state_.q = T.rotation();
  const double pvv = state_.P_position(1, 1), pww = state_.P_rotation(1, 1);
  state_.P_position << sigma_mm * sigma_mm, 0.0, 0.0, pvv;
  state_.P_rotation << sigma_rad * sigma_rad, 0.0, 0.0, pww;
}

Pose PoseFilter::pose_at(double t_s) const {
  PoseFilter moved = *this;
  moved.predict(t_s);
  auto pose = Pose::from_quaternion(moved.state_.q, moved.state_.p_mm);
  return pose ? *pose : Pose{};
}

double PoseFilter::position_sigma_mm(double t_s) const {
  if (!state_.initialised) return kInf;
  const double dt = std::max(0.0, t_s - state_.t_s);
  return std::sqrt(propagate(state_.P_position, dt, options_.accel_psd_mm2_s3)(0, 0));
}

double PoseFilter::rotation_sigma_rad(double t_s) const {
  if (!state_.initialised) return kInf;
  const double dt = std::max(0.0, t_s - state_.t_s);
  return std::sqrt(propagate(state_.P_rotation, dt, options_.angular_accel_psd_rad2_s3)(0, 0));
}

}  // namespace hybridtrack::fusion
