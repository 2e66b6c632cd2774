#pragma once
/// The recent past of the served poses, for a live view's strip chart: per tool, the last
/// `span_s` (60 s) in buckets of `bucket_s` (50 ms, 20 per second), each holding the worst of
/// what was served in it (largest bound and true error, every flag raised, how many poses
/// were Ok), so a short moment of a pose not being Ok is never hidden between two drawn
/// points. And the moments worth marking: a tool's status leaving Ok (with the flags that
/// give the reason) or returning to it, the optics losing or finding a tool, the EM
/// detectors starting or stopping to flag it.
///
/// `add` is called by one thread (the fusion thread) and allocates nothing once
/// constructed; `buckets` and `events` by any.

#include <array>
#include <cstdint>
#include <limits>
#include <mutex>
#include <span>
#include <string_view>
#include <vector>

#include "hybridtrack/core/sample.hpp"
#include "hybridtrack/core/tracking_status.hpp"
#include "hybridtrack/session/pose_tally.hpp"

namespace hybridtrack::session {

/// One tool's poses served in [t_s, t_s + bucket_s).
struct HistoryBucket {
  double t_s = 0.0;  ///< start of the bucket (session time, s)
  /// Largest error bound served (mm; +inf when a pose had none, e.g. Missing).
  double bound_max_mm = 0.0;
  /// Largest true error (mm); NaN without truth.
  double error_max_mm = std::numeric_limits<double>::quiet_NaN();
  std::uint32_t flags = 0;  ///< every `ToolPoseFlag` raised in the bucket
  std::uint16_t poses = 0;  ///< poses served
  std::uint16_t ok = 0;     ///< of those, Ok
  /// The status of the bucket's worst moment: the last status other than Ok, else Ok.
  TrackingStatus status = TrackingStatus::Ok;
  std::array<std::uint16_t, 4> by_source{};  ///< poses per `Source`
};

/// What happened to a tool at one moment.
enum class HistoryEventKind : std::uint8_t {
  NotOk,          ///< the served status left Ok (`status`, `flags` say why)
  Ok,             ///< it returned to Ok
  Occluded,       ///< the optics lost the tool (kFlagOccluded raised)
  Seen,           ///< the optics see it again
  EmDistorted,    ///< the EM detectors flag it (kFlagEmDistorted raised)
  EmUndistorted,  ///< they stopped
};

/// "not ok", "ok", "occluded", "seen", "em distorted", "em undistorted".
[[nodiscard]] std::string_view to_string(HistoryEventKind kind) noexcept;

struct HistoryEvent {
  double t_s = 0.0;
  std::uint32_t tool = 0;
  HistoryEventKind kind = HistoryEventKind::NotOk;
  TrackingStatus status = TrackingStatus::Ok;  ///< the status served then
  std::uint32_t flags = 0;                     ///< the flags served then
};

class PoseHistory {
 public:
  /// `tools` per pose set; the last `span_s` in buckets of `bucket_s`; the newest `max_events`
  /// events. Both > 0 (else 60 s and 0.05 s).
  explicit PoseHistory(std::size_t tools, double span_s = 60.0, double bucket_s = 0.05,
                       std::size_t max_events = 512);

  /// One served set (tool order), as `PoseTally::add` judged it.
  void add(std::span<const JudgedPose> poses);

  /// Tool `tool`'s closed buckets that start after `after_s`, oldest first (at most the
  /// span). The bucket still filling is not among them.
  [[nodiscard]] std::vector<HistoryBucket> buckets(std::size_t tool, double after_s) const;
  /// Events after `after_s`, oldest first (at most `max_events`).
  [[nodiscard]] std::vector<HistoryEvent> events(double after_s) const;
  /// Events dropped because more happened than `max_events` since they were made.
  [[nodiscard]] std::uint64_t events_dropped() const;

  [[nodiscard]] double bucket_s() const { return bucket_s_; }
  [[nodiscard]] std::size_t tools() const { return tools_.size(); }

 private:
  /// Fixed capacity, keeps the newest items.
  template <class T>
  struct Ring {
    std::vector<T> items;  ///< capacity: sized once
    std::size_t next = 0, count = 0;
    /// Adds `item`; false when it took the place of the oldest.
    bool push(const T& item) {
      const bool had_room = count < items.size();
      items[next] = item;
      next = (next + 1) % items.size();
      if (had_room) ++count;
      return had_room;
    }
    /// The items for which `keep(item)` holds, oldest first.
    template <class Keep>
    [[nodiscard]] std::vector<T> copy_if(Keep keep) const {
      std::vector<T> out;
      out.reserve(count);
      for (std::size_t i = 0; i < count; ++i) {
        const T& item = items[(next + items.size() - count + i) % items.size()];
        if (keep(item)) out.push_back(item);
      }
      return out;
    }
  };
  struct ToolRing {
    Ring<HistoryBucket> closed;  ///< capacity span / bucket
    HistoryBucket open;
    bool has_open = false;
    bool served = false;  ///< a pose was served (edges need one before)
    TrackingStatus last_status = TrackingStatus::Ok;
    std::uint32_t last_flags = 0;
  };
  void note(const HistoryEvent& event);

  double bucket_s_;
  mutable std::mutex mutex_;
  std::vector<ToolRing> tools_;
  Ring<HistoryEvent> events_;  ///< capacity max_events
  std::uint64_t events_dropped_ = 0;
};

}  // namespace hybridtrack::session
