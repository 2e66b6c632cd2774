#include "hybridtrack/fusion/arbitration.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <utility>

namespace hybridtrack::fusion {
namespace {

double age_of(const Candidate& c, double t_request_s) {
  return std::max(0.0, t_request_s - c.t_s);
}

/// A candidate with a pose worth showing (measured, whatever its status says).
bool holds_pose(const Candidate& c) {
  return c.present && c.status != TrackingStatus::Missing && c.status != TrackingStatus::Invalid;
}

ToolPose serve(std::uint32_t tool, double t_request_s, const Candidate& c, Source source, TrackingStatus status) {
  ToolPose out;
  out.tool = tool;
  out.t_s = t_request_s;
  out.T_ref_tool = c.T_ref_tool;
  out.source = source;
  out.status = status;
  out.error_bound_mm = c.error_mm;
  out.age_s = age_of(c, t_request_s);
  return out;
}

}  // namespace

Result<void> validate(const ArbitrationOptions& o) {
  const auto positive = [](double v) { return std::isfinite(v) && v > 0.0; };
  if (!positive(o.max_optical_age_s)) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("max_optical_age_s {} is not finite and > 0", o.max_optical_age_s));
  }
  if (!positive(o.max_em_age_s)) {
    return fail(ErrorCode::InvalidArgument, fmt::format("max_em_age_s {} is not finite and > 0", o.max_em_age_s));
  }
  if (!positive(o.error_limit_mm)) {
    return fail(ErrorCode::InvalidArgument, fmt::format("error_limit_mm {} is not finite and > 0", o.error_limit_mm));
  }
  if (!std::isfinite(o.missing_after_s) || o.missing_after_s < std::max(o.max_optical_age_s, o.max_em_age_s)) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("missing_after_s {} is not finite and >= the maximum ages ({}, {})", o.missing_after_s,
                            o.max_optical_age_s, o.max_em_age_s));
  }
  return {};
}

ToolPose arbitrate(std::uint32_t tool, double t_request_s, const Candidate& optical, const Candidate& em,
                   const ArbitrationOptions& options) {
  const bool optical_current = optical.present && age_of(optical, t_request_s) <= options.max_optical_age_s;
  const bool em_current = em.present && age_of(em, t_request_s) <= options.max_em_age_s;
  const auto within = [&](const Candidate& c) { return c.error_mm <= options.error_limit_mm; };

  // 1.-2. The paper's order: optical if it can deliver, else valid EM.
  if (optical_current && optical.status == TrackingStatus::Ok && within(optical)) {
    return serve(tool, t_request_s, optical, Source::Optical, TrackingStatus::Ok);
  }
  if (em_current && em.status == TrackingStatus::Ok && within(em)) {
    return serve(tool, t_request_s, em, Source::Em, TrackingStatus::Ok);
  }

  // 3. No valid data: say why, with the pose that was measured when there is one.
  const auto not_ok = [&](const Candidate& c) {
    return c.status == TrackingStatus::Ok ? TrackingStatus::Uncertain : c.status;
  };
  if (optical_current && holds_pose(optical))
    return serve(tool, t_request_s, optical, Source::Optical, not_ok(optical));
  if (em_current && holds_pose(em)) return serve(tool, t_request_s, em, Source::Em, not_ok(em));

  // No current pose: the newest measurement that holds one, if it is recent enough.
  const Candidate* newest = nullptr;
  Source newest_source = Source::None;
  for (const auto& [c, source] : {std::pair{&optical, Source::Optical}, std::pair{&em, Source::Em}}) {
    if (holds_pose(*c) && (newest == nullptr || c->t_s > newest->t_s)) {
      newest = c;
      newest_source = source;
    }
  }
  if (newest != nullptr && age_of(*newest, t_request_s) <= options.missing_after_s) {
    return serve(tool, t_request_s, *newest, newest_source, TrackingStatus::Stale);
  }
  ToolPose out;
  out.tool = tool;
  out.t_s = t_request_s;
  out.status = TrackingStatus::Missing;
  return out;
}

}  // namespace hybridtrack::fusion
