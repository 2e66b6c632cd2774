#include "hybridtrack/session/pose_history.hpp"

#include <algorithm>
#include <cmath>

namespace hybridtrack::session {
namespace {

constexpr std::uint16_t kCountMax = std::numeric_limits<std::uint16_t>::max();

}  // namespace

std::string_view to_string(HistoryEventKind kind) noexcept {
  switch (kind) {
    case HistoryEventKind::NotOk: return "not ok";
    case HistoryEventKind::Ok: return "ok";
    case HistoryEventKind::Occluded: return "occluded";
    case HistoryEventKind::Seen: return "seen";
    case HistoryEventKind::EmDistorted: return "em distorted";
    case HistoryEventKind::EmUndistorted: return "em undistorted";
  }
  return "unknown";
}

PoseHistory::PoseHistory(std::size_t tools, double span_s, double bucket_s, std::size_t max_events)
    : bucket_s_(std::isfinite(bucket_s) && bucket_s > 0.0 ? bucket_s : 0.05), tools_(tools) {
  const double span = std::isfinite(span_s) && span_s > 0.0 ? span_s : 60.0;
  const auto capacity = static_cast<std::size_t>(std::max(1.0, std::ceil(span / bucket_s_)));
  for (ToolRing& t : tools_) t.closed.items.resize(capacity);
  events_.items.resize(std::max<std::size_t>(max_events, 1));
}

void PoseHistory::note(const HistoryEvent& event) {
  if (!events_.push(event)) ++events_dropped_;
}

void PoseHistory::add(std::span<const JudgedPose> poses) {
  std::lock_guard lock(mutex_);
  const std::size_t n = std::min(poses.size(), tools_.size());
  for (std::size_t k = 0; k < n; ++k) {
    const ToolPose& p = poses[k].pose;
    if (!std::isfinite(p.t_s)) continue;
    ToolRing& tool = tools_[k];
    const double start = std::floor(p.t_s / bucket_s_) * bucket_s_;
    // A later bucket closes the open one; an earlier time (a clock that stepped back) joins
    // the open bucket rather than reorder the past.
    if (tool.has_open && start > tool.open.t_s + 0.5 * bucket_s_) {
      (void)tool.closed.push(tool.open);
      tool.has_open = false;
    }
    if (!tool.has_open) {
      tool.open = HistoryBucket{};
      tool.open.t_s = start;
      tool.has_open = true;
    }
    HistoryBucket& b = tool.open;
    const double bound = std::isnan(p.error_bound_mm) ? std::numeric_limits<double>::infinity() : p.error_bound_mm;
    b.bound_max_mm = b.poses == 0 ? bound : std::max(b.bound_max_mm, bound);
    if (!std::isnan(poses[k].error_mm)) {
      b.error_max_mm = std::isnan(b.error_max_mm) ? poses[k].error_mm : std::max(b.error_max_mm, poses[k].error_mm);
    }
    b.flags |= p.flags;
    if (b.poses < kCountMax) ++b.poses;
    const bool ok = p.status == TrackingStatus::Ok;
    if (ok && b.ok < kCountMax) ++b.ok;
    if (!ok) b.status = p.status;
    const auto source = static_cast<std::size_t>(p.source);
    if (source < b.by_source.size() && b.by_source[source] < kCountMax) ++b.by_source[source];

    // Edges, against the tool's previous pose.
    const auto edge = [&](bool was, bool is, HistoryEventKind on, HistoryEventKind off) {
      if (was != is) note({p.t_s, static_cast<std::uint32_t>(k), is ? on : off, p.status, p.flags});
    };
    if (tool.served) {
      edge(tool.last_status != TrackingStatus::Ok, !ok, HistoryEventKind::NotOk, HistoryEventKind::Ok);
      edge((tool.last_flags & kFlagOccluded) != 0, (p.flags & kFlagOccluded) != 0, HistoryEventKind::Occluded,
           HistoryEventKind::Seen);
      edge((tool.last_flags & kFlagEmDistorted) != 0, (p.flags & kFlagEmDistorted) != 0,
           HistoryEventKind::EmDistorted, HistoryEventKind::EmUndistorted);
    } else if (!ok) {
      note({p.t_s, static_cast<std::uint32_t>(k), HistoryEventKind::NotOk, p.status, p.flags});
    }
    tool.served = true;
    tool.last_status = p.status;
    tool.last_flags = p.flags;
  }
}

std::vector<HistoryBucket> PoseHistory::buckets(std::size_t tool, double after_s) const {
  std::lock_guard lock(mutex_);
  if (tool >= tools_.size()) return {};
  return tools_[tool].closed.copy_if([after_s](const HistoryBucket& b) { return b.t_s > after_s; });
}

std::vector<HistoryEvent> PoseHistory::events(double after_s) const {
  std::lock_guard lock(mutex_);
  return events_.copy_if([after_s](const HistoryEvent& e) { return e.t_s > after_s; });
}

std::uint64_t PoseHistory::events_dropped() const {
  std::lock_guard lock(mutex_);
  return events_dropped_;
}

}  // namespace hybridtrack::session
