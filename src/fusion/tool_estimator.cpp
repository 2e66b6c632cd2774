#include "hybridtrack/fusion/tool_estimator.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include "hybridtrack/core/numbers.hpp"

namespace hybridtrack::fusion {
namespace {

Pose make_pose(const Eigen::Quaterniond& q, const Eigen::Vector3d& p) {
  auto pose = Pose::from_quaternion(q.normalized(), p);
  return pose ? *pose : Pose{};
}

}  // namespace

std::string_view to_string(FusionMode mode) {
  return mode == FusionMode::Arbitration ? "arbitration" : "fused";
}

Result<FusionMode> parse_fusion_mode(std::string_view text) {
  if (text == "arbitration") return FusionMode::Arbitration;
  if (text == "fused") return FusionMode::Fused;
  return fail(ErrorCode::InvalidArgument, fmt::format("unknown fusion mode '{}' (known: arbitration, fused)", text));
}

Result<void> validate(const FusionOptions& o) {
  if (auto v = validate(o.limits); !v) return v;
  if (auto v = validate(o.filter); !v) return v;
  if (auto v = validate(o.bias); !v) return v;
  const auto positive = [](double v) { return std::isfinite(v) && v > 0.0; };
  if (!positive(o.bound_sigmas)) {
    return fail(ErrorCode::InvalidArgument, fmt::format("bound_sigmas {} is not finite and > 0", o.bound_sigmas));
  }
  if (!(std::isfinite(o.calibration_allowance_mm) && o.calibration_allowance_mm >= 0.0)) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("calibration_allowance_mm {} is not finite and >= 0", o.calibration_allowance_mm));
  }
  if (!(std::isfinite(o.handover_s) && o.handover_s >= 0.0)) {
    return fail(ErrorCode::InvalidArgument, fmt::format("handover_s {} is not finite and >= 0", o.handover_s));
  }
  if (!positive(o.gate_nis)) {
    return fail(ErrorCode::InvalidArgument, fmt::format("gate_nis {} is not finite and > 0", o.gate_nis));
  }
  if (!positive(o.gate_nis_with_optical)) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("gate_nis_with_optical {} is not finite and > 0", o.gate_nis_with_optical));
  }
  if (!(std::isfinite(o.max_handover_mm) && o.max_handover_mm >= 0.0)) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("max_handover_mm {} is not finite and >= 0", o.max_handover_mm));
  }
  if (!(std::isfinite(o.time_bound_s) && o.time_bound_s >= 0.0)) {
    return fail(ErrorCode::InvalidArgument, fmt::format("time_bound_s {} is not finite and >= 0", o.time_bound_s));
  }
  if (!(std::isfinite(o.em_systematic_extra_mm) && o.em_systematic_extra_mm >= 0.0)) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("em_systematic_extra_mm {} is not finite and >= 0", o.em_systematic_extra_mm));
  }
  if (!positive(o.em_reset_after_s)) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("em_reset_after_s {} is not finite and > 0", o.em_reset_after_s));
  }
  if (!(std::isfinite(o.em_systematic_sigma_mm) && o.em_systematic_sigma_mm >= 0.0)) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("em_systematic_sigma_mm {} is not finite and >= 0", o.em_systematic_sigma_mm));
  }
  if (!positive(o.prediction_memory_s)) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("prediction_memory_s {} is not finite and > 0", o.prediction_memory_s));
  }
  if (!positive(o.optical_sigma_rad)) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("optical_sigma_rad {} is not finite and > 0", o.optical_sigma_rad));
  }
  return {};
}

ToolEstimator::ToolEstimator(std::uint32_t tool, const FusionOptions& options)
    : tool_(tool), options_(options), filter_(options.filter), bias_(options.bias) {}

void ToolEstimator::on_optical(double t_s, const Pose& T, TrackingStatus status, double sigma_mm) {
  ++stats_.optical;
  optical_known_ = true;
  const bool ok = status == TrackingStatus::Ok && sigma_mm > 0.0 && std::isfinite(sigma_mm);
  optical_.present = true;
  optical_.t_s = t_s;
  optical_.T_ref_tool = T;
  optical_.status = ok ? TrackingStatus::Ok : status;
  optical_.error_mm = ok ? options_.bound_sigmas * sigma_mm : kInf;
  if (!ok || options_.mode == FusionMode::Arbitration) return;
  optical_sigma_mm_ = sigma_mm;

  observe_bias(t_s, T, sigma_mm);
  // How far the filter's prediction from the last optical frame misses this one, beyond the
  // noise of both; a pose served between frames may miss as much (scaled by age^2). Taken
  // only when the frame is fused: a restart leaves the old track behind.
  double miss_now = 0.0;
  if (filter_.initialised() && t_s > last_optical_fused_s_) {
    const double horizon = t_s - last_optical_fused_s_;
    const double miss = (filter_.pose_at(t_s).translation() - T.translation()).norm() -
                        options_.bound_sigmas * std::hypot(sigma_mm, filter_.position_sigma_mm(t_s));
    if (miss > 0.0 && horizon > 0.0) miss_now = miss / (horizon * horizon);
  }
  const auto note_miss = [&] {
    const double decayed =
        prediction_miss_mm_s2_ * std::exp(-(t_s - prediction_miss_t_s_) / options_.prediction_memory_s);
    if (!(miss_now >= decayed)) return;
    prediction_miss_mm_s2_ = miss_now;
    prediction_miss_t_s_ = t_s;
  };
  if (!filter_.initialised()) {
    restart_filter(t_s, T, sigma_mm, options_.optical_sigma_rad);
  } else {
    const FilterUpdate test = filter_.test(t_s, T, sigma_mm, options_.optical_sigma_rad);
    if (!test.applied) {
      ++stats_.too_late;
      return;
    }
    if (test.nis > options_.gate_nis) {
      restart_filter(t_s, T, sigma_mm, options_.optical_sigma_rad);  // the optics are the reference
    } else {
      note_miss();
      (void)filter_.update(t_s, T, sigma_mm, options_.optical_sigma_rad);
    }
  }
  ++stats_.optical_fused;
  last_optical_fused_s_ = std::max(last_optical_fused_s_, t_s);
}

void ToolEstimator::observe_bias(double t_s, const Pose& T_optical, double sigma_optical_mm) {
  // The raw EM poses bracketing t_s (the ring holds them in time order of arrival).
  const EmRecord* before = nullptr;
  const EmRecord* after = nullptr;
  for (std::size_t k = 0; k < history_count_; ++k) {
    const EmRecord& r = history_[(history_next_ + kHistory - 1 - k) % kHistory];  // newest first
    if (r.t_s >= t_s) {
      after = &r;
    } else {
      before = &r;
      break;
    }
  }
  if (after == nullptr) {  // newer than every EM pose: wait for the next one
    pending_bias_ = true;
    pending_t_s_ = t_s;
    pending_T_ = T_optical;
    pending_sigma_mm_ = sigma_optical_mm;
    return;
  }
  pending_bias_ = false;
  Pose T_em = after->T_ref_tool;
  double sigma_em = after->sigma_mm;
  if (before != nullptr) {
    const double span = after->t_s - before->t_s;
    if (span > options_.limits.max_em_age_s) return;  // a gap in the EM stream
    T_em = interpolate(before->T_ref_tool, after->T_ref_tool, span > 0.0 ? (t_s - before->t_s) / span : 0.0);
    sigma_em = std::max(before->sigma_mm, after->sigma_mm);
  } else if (after->t_s - t_s > 1e-9) {
    return;  // nothing before it to interpolate from
  }
  (void)bias_.observe(t_s, T_optical, T_em, sigma_optical_mm, sigma_em);
  const double l_after = after->calibration_error_mm;
  const double l_before = before != nullptr ? before->calibration_error_mm : l_after;
  local_error_seen_mm_ = max_or_nan(l_before, l_after);
}

void ToolEstimator::restart_filter(double t_s, const Pose& T, double sigma_mm, double sigma_rad) {
  if (filter_.initialised()) ++stats_.filter_restarts;
  filter_.reanchor(t_s, T, sigma_mm, sigma_rad);
  restarted_ = true;
  em_gated_since_s_ = std::numeric_limits<double>::quiet_NaN();
}

void ToolEstimator::on_em(const EmToolMeasurement& m) {
  ++stats_.em;
  const double dt = em_.present ? std::max(0.0, m.t_s - em_.t_s) : 0.0;
  const double alpha = em_.present ? -std::expm1(-dt / kFieldChangeTauS) : 1.0;
  distorted_share_ += alpha * ((m.status == TrackingStatus::Distorted ? 1.0 : 0.0) - distorted_share_);
  if (distorted_share_ >= 0.5) distorted_run_s_ = m.t_s;
  em_status_ = m.status;
  em_sigma_mm_ = m.sigma_mm;
  if (m.status == TrackingStatus::Distorted) ++stats_.em_distorted;
  em_.present = true;
  em_.t_s = m.t_s;
  em_.T_ref_tool = m.T_ref_tool;
  em_.status = m.status;
  em_.error_mm = m.has_pose() ? options_.bound_sigmas * m.sigma_mm + options_.calibration_allowance_mm : kInf;
  if (options_.mode == FusionMode::Arbitration || !m.has_pose()) return;
  if (m.status == TrackingStatus::Distorted) return;

  history_[history_next_] = EmRecord{m.t_s, m.T_ref_tool, m.sigma_mm, m.calibration_error_mm};
  history_next_ = (history_next_ + 1) % kHistory;
  history_count_ = std::min(history_count_ + 1, kHistory);
  if (pending_bias_ && m.t_s >= pending_t_s_) observe_bias(pending_t_s_, pending_T_, pending_sigma_mm_);

  const bool optical_current = m.t_s - last_optical_fused_s_ <= options_.limits.max_optical_age_s;
  Pose T = m.T_ref_tool;
  bool with_bias = false;
  if (!optical_current && bias_.settling()) bias_.abandon();  // lost before it settled on a change
  if (bias_.trusted() && !bias_.unusual() && (!optical_current || bias_.calm())) {
    T = bias_.apply(m.T_ref_tool);
    with_bias = true;
  } else if (optical_current || bias_.jumps() > 0 || bias_.distrusted() || m.status != TrackingStatus::Ok) {
    // With the optics in view an unsettled EM pose adds only its error; after a jump, or a
    // change of the field seen elsewhere, it is suspect; outside the calibrated volume it
    // is uncorrected.
    return;
  }
  const double sigma_mm =
      optical_current ? std::hypot(m.sigma_mm, options_.em_systematic_sigma_mm) : m.sigma_mm;
  if (!filter_.initialised()) {
    restart_filter(m.t_s, T, sigma_mm, m.sigma_rad);
  } else {
    const FilterUpdate test = filter_.test(m.t_s, T, sigma_mm, m.sigma_rad);
    if (!test.applied) {
      ++stats_.too_late;
      return;
    }
    if (test.nis > (optical_current ? options_.gate_nis_with_optical : options_.gate_nis)) {
      ++stats_.em_gated;
      if (std::isnan(em_gated_since_s_)) em_gated_since_s_ = m.t_s;
      if (optical_current || m.t_s - em_gated_since_s_ < options_.em_reset_after_s) return;
      restart_filter(m.t_s, T, sigma_mm, m.sigma_rad);  // EM has disagreed for long: follow it
    } else {
      (void)filter_.update(m.t_s, T, sigma_mm, m.sigma_rad);
      em_gated_since_s_ = std::numeric_limits<double>::quiet_NaN();
    }
  }
  ++stats_.em_fused;
  last_em_fused_s_ = std::max(last_em_fused_s_, m.t_s);
  em_fused_with_bias_ = with_bias;
  p_em_last_mm_ = m.T_ref_tool.translation();
  local_error_last_mm_ = m.calibration_error_mm;
}

void ToolEstimator::distrust_bias(double t_s, bool new_change) {
  if (t_s - last_optical_fused_s_ <= options_.limits.max_optical_age_s) {
    if (new_change) bias_.resettle(t_s);
  } else {
    bias_.distrust(t_s);
  }
}

double ToolEstimator::em_local_error_mm() const {
  if (em_fused_with_bias_) {
    const double step = local_error_last_mm_ - local_error_seen_mm_;
    return std::isfinite(step) ? std::max(0.0, step) : 0.0;
  }
  return std::isfinite(local_error_last_mm_) ? local_error_last_mm_ : options_.calibration_allowance_mm;
}

double ToolEstimator::em_systematic_mm(double t_s) const {
  return (em_fused_with_bias_ ? bias_.bound_mm(t_s, p_em_last_mm_) : 0.0) + em_local_error_mm();
}

ToolPose ToolEstimator::serve(double t_s) {
  const ArbitrationOptions& lim = options_.limits;
  std::uint32_t flags = 0;
  if (optical_known_ && !(optical_.status == TrackingStatus::Ok && t_s - optical_.t_s <= lim.max_optical_age_s)) {
    flags |= kFlagOccluded;
  }
  if (em_.present && t_s - em_.t_s <= lim.max_em_age_s) {
    if (em_status_ == TrackingStatus::Distorted) flags |= kFlagEmDistorted;
    if (em_status_ == TrackingStatus::OutOfVolume) flags |= kFlagEmOutOfVolume;
  }
  if (bias_.unusual() || (bias_.jumps() > 0 && !bias_.trusted())) flags |= kFlagRegistrationDrift;
  if (bias_.distrusted()) flags |= kFlagFieldChanged;

  ToolPose out;
  if (options_.mode == FusionMode::Arbitration) {
    out = arbitrate(tool_, t_s, optical_, em_, lim);
  } else if (!filter_.initialised()) {
    out = arbitrate(tool_, t_s, optical_, em_, lim);
    if (out.status == TrackingStatus::Ok) out.status = TrackingStatus::Uncertain;  // nothing fused yet
  } else {
    out = serve_fused(t_s);
    flags |= out.flags;
  }
  out.flags = flags;
  return out;
}

ToolPose ToolEstimator::serve_fused(double t_s) {
  const ArbitrationOptions& lim = options_.limits;
  ToolPose out;
  out.tool = tool_;
  out.t_s = t_s;
  const double age_optical = t_s - last_optical_fused_s_;
  const double age_em = t_s - last_em_fused_s_;
  const bool optical_current = age_optical <= lim.max_optical_age_s;
  const bool em_current = age_em <= lim.max_em_age_s;
  out.age_s = std::max(0.0, std::min(age_optical, age_em));

  // A stale estimate is shown where it was last current, not extrapolated further.
  const double t_last = std::max(last_optical_fused_s_, last_em_fused_s_);
  const double t_pose = (optical_current || em_current) ? t_s : std::min(t_s, t_last + lim.max_em_age_s);
  const Pose filtered = filter_.pose_at(t_pose);
  const double sigma = filter_.position_sigma_mm(t_pose);

  Source source = last_source_;
  if (optical_current && em_current) {
    source = Source::Fused;
  } else if (optical_current) {
    source = Source::Optical;
  } else if (em_current) {
    source = Source::Em;
  }

  // Hand-over: keep the step to the new estimate as a shrinking offset.
  if (served_ && options_.handover_s > 0.0 && (restarted_ || source != last_source_)) {
    const PoseFilterState& s = filter_.state();
    const double back = std::max(0.0, t_pose - last_t_s_);
    const Eigen::Vector3d p_then = filtered.translation() - back * s.v_mm_s;
    const Eigen::Quaterniond q_then = quaternion_exp(-back * s.w_rad_s) * filtered.rotation();
    offset_p_mm_ = last_pose_.translation() - p_then;
    offset_r_rad_ = quaternion_log(last_pose_.rotation() * q_then.conjugate());
    offset_t_s_ = t_s;
    if (offset_p_mm_.norm() > options_.max_handover_mm) {  // the old output was wrong: jump
      offset_p_mm_.setZero();
      offset_r_rad_.setZero();
    }
  }
  restarted_ = false;
  const double remaining =
      options_.handover_s > 0.0 ? std::clamp(1.0 - (t_s - offset_t_s_) / options_.handover_s, 0.0, 1.0) : 0.0;
  const Eigen::Vector3d offset = remaining * offset_p_mm_;
  out.T_ref_tool = make_pose(quaternion_exp(remaining * offset_r_rad_) * filtered.rotation(),
                             filtered.translation() + offset);
  if (remaining > 0.0 && offset.norm() > 1e-3) out.flags |= kFlagHandOver;

  double systematic = 0.0;
  if (optical_current) {
    if (em_current) {
      const double so2 = optical_sigma_mm_ * optical_sigma_mm_, se2 = em_sigma_mm_ * em_sigma_mm_;
      systematic = so2 / (so2 + se2) * em_systematic_mm(t_s);
    }
  } else if (last_em_fused_s_ > -kInf) {
    systematic = em_systematic_mm(t_s) + options_.em_systematic_extra_mm;
  }
  // A pose predicted beyond its last optical frame may miss as the recent predictions did.
  if (optical_current && age_optical > 0.0 && std::isfinite(prediction_miss_t_s_)) {
    const double miss = prediction_miss_mm_s2_ * std::exp(-(t_s - prediction_miss_t_s_) / options_.prediction_memory_s);
    systematic += miss * age_optical * age_optical;
  }
  // A measurement stamped up to time_bound_s off its true time is off by the distance moved.
  systematic += options_.time_bound_s * filter_.state().v_mm_s.norm();
  out.error_bound_mm = options_.bound_sigmas * sigma + systematic + offset.norm();
  out.error_bound_systematic_mm = systematic;
  out.source = source;

  const bool em_distorted_now = em_status_ == TrackingStatus::Distorted && t_s - em_.t_s <= lim.max_em_age_s;
  if (!optical_current && !em_current && !em_distorted_now) {
    out.status = out.age_s <= lim.missing_after_s ? TrackingStatus::Stale : TrackingStatus::Missing;
    if (out.status == TrackingStatus::Missing) {
      out.source = Source::None;
      out.T_ref_tool = Pose{};
      out.error_bound_mm = kInf;
    }
  } else if (!optical_current && em_distorted_now) {
    out.status = TrackingStatus::Distorted;
  } else if (!optical_current && em_status_ == TrackingStatus::OutOfVolume) {
    out.status = TrackingStatus::Uncertain;  // EM alone and uncorrected: never Ok (em_input.hpp)
  } else {
    out.status = out.error_bound_mm <= lim.error_limit_mm ? TrackingStatus::Ok : TrackingStatus::Uncertain;
    if (out.status == TrackingStatus::Uncertain && !optical_current &&
        out.error_bound_mm - em_local_error_mm() <= lim.error_limit_mm) {
      out.flags |= kFlagCalibrationError;
    }
  }

  served_ = true;
  last_source_ = source;
  last_t_s_ = t_s;
  last_pose_ = out.T_ref_tool;
  return out;
}

}  // namespace hybridtrack::fusion
