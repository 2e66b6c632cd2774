#pragma once
/// Per-tool running figures of the poses a session serves (the live view's rows and the
/// summary's table), and their true errors when a truth source exists. The truth is an
/// optional sink: only a simulated session (or emulated devices with the scene's clock) has
/// one, and nothing of it ever reaches the estimator.

#include <array>
#include <cstdint>
#include <limits>
#include <mutex>
#include <span>
#include <vector>

#include "hybridtrack/core/pose.hpp"
#include "hybridtrack/core/tool_pose.hpp"

namespace hybridtrack::session {

/// The true pose of every tool, in the frame the poses are served in.
class TruthSource {
 public:
  virtual ~TruthSource() = default;
  /// T_ref_tool_true of each tool (in tool order) at session time `t_s` (s) into `out`
  /// (one per tool).
  virtual void true_poses(double t_s, std::span<Pose> out) const = 0;
};

/// A served pose and its true error.
struct JudgedPose {
  ToolPose pose;
  double error_mm = std::numeric_limits<double>::quiet_NaN();  ///< of the tool origin (mm); NaN: no truth
};

/// One tool's figures so far.
struct ToolTally {
  std::uint64_t served = 0, ok = 0;
  std::uint64_t ok_above_bound = 0;  ///< Ok poses whose true error exceeds their bound (truth only)
  std::uint64_t ok_above_limit = 0;  ///< Ok poses whose true error exceeds the error limit (truth only)
  double ok_error_sum = 0.0, ok_error_max = 0.0;  ///< of Ok poses (mm; truth only)
  std::array<std::uint64_t, 4> by_source{};       ///< served, per `Source`
  JudgedPose last;
  double first_t = 0.0, last_t = 0.0;  ///< times of the first and last pose (s)

  [[nodiscard]] double ok_share() const { return served ? static_cast<double>(ok) / static_cast<double>(served) : 0.0; }
  /// Mean true error of the Ok poses (mm); NaN without truth or Ok poses.
  [[nodiscard]] double ok_error_mean_mm(bool has_truth) const;
};

/// Tallies served pose sets. `add` is called by one thread (the fusion thread), `snapshot`
/// by any. Allocation-free per pose set once constructed.
class PoseTally {
 public:
  /// `tools` per set; `error_limit_mm` the served limit; `truth` may be null (no truth).
  PoseTally(std::size_t tools, double error_limit_mm, const TruthSource* truth);

  /// One served set (one pose per tool, tool order). Returns the judged poses, valid until
  /// the next call.
  std::span<const JudgedPose> add(std::span<const ToolPose> poses);

  [[nodiscard]] std::vector<ToolTally> snapshot() const;
  [[nodiscard]] bool has_truth() const { return truth_ != nullptr; }

 private:
  double error_limit_mm_;
  const TruthSource* truth_;
  std::vector<Pose> T_true_;
  std::vector<JudgedPose> judged_;
  mutable std::mutex mutex_;
  std::vector<ToolTally> tally_;
};

}  // namespace hybridtrack::session
