#pragma once
/// The estimator of one tool: it takes the tool's optical and EM measurements (already on
/// one clock and in the reference frame) and serves its pose on request, in one of two modes.
///
/// `arbitration` (the paper's Fig. 1, the baseline): the newest optical pose if it can
/// deliver, else the newest EM pose if it is valid; no filter, no bias, no smoothing.
///
/// `fused` (default): a constant-velocity Kalman filter on SE(3) (`PoseFilter`) fed by
/// optical poses and by EM poses corrected with the online bias (`EmBiasTracker`), each
/// weighted by its noise; EM bridges occlusions. EM is fused only when it can be trusted:
/// not flagged by a detector, and with the optics in view only when its bias is settled and
/// its residual usual; with the optics blocked, with a settled bias, or, before any bias
/// exists, when the reading was corrected inside the calibrated volume. A filter that
/// disagrees with the optics beyond the gate is restarted from them.
///
/// Error bound (mm, of the tool origin): k sigma_filter + systematic + hand-over offset,
/// with k = `bound_sigmas` and sigma_filter the filter's per-axis position sigma at the
/// request time. Systematic: with the optics current, the EM share of the estimate
/// (sigma_opt^2 / (sigma_opt^2 + sigma_em^2)) times the EM systematic bound, else the whole
/// EM systematic bound. That is, for EM corrected without a bias, the calibration's local
/// error L(p) where the tool's sensors are (`EmToolMeasurement::calibration_error_mm`; the
/// global `calibration_allowance_mm` when the calibration has no map). With a held bias it
/// is the bias's `bound_mm` plus max(0, L(p) - L(p_seen)): the bias absorbed the static
/// residual where the optics last saw the tool, and a region whose held-out residuals are
/// larger (close steel) leaves that much more; the bias's slope term covers the smooth
/// part. Plus the clock's share, |v| `time_bound_s` (v: the filter's velocity; the paper's
/// arbitration has no such term). A pose with a larger bound than `error_limit_mm` is
/// `Uncertain`, flagged `kFlagCalibrationError` when EM alone carries it and the local
/// error's part is what puts it beyond.
///
/// Hand-over: when the source set changes or the filter restarts, the step between the last
/// served pose and the new estimate is kept as an offset that shrinks linearly to zero over
/// `handover_s`, so the output moves smoothly; its size is part of the bound meanwhile. A
/// step larger than `max_handover_mm` is a correction of a wrong output and is not smoothed.
///
/// Staleness (both modes): with no measurement younger than the current ages, the last
/// estimate is `Stale` up to `missing_after_s`, then `Missing`.

#include <algorithm>
#include <array>
#include <cstdint>
#include <limits>
#include <string_view>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/core/pose.hpp"
#include "hybridtrack/core/tracking_status.hpp"
#include "hybridtrack/fusion/arbitration.hpp"
#include "hybridtrack/fusion/em_bias.hpp"
#include "hybridtrack/fusion/em_tool.hpp"
#include "hybridtrack/fusion/pose_filter.hpp"
#include "hybridtrack/fusion/tool_pose.hpp"

namespace hybridtrack::fusion {

/// How a tool's pose is estimated.
enum class FusionMode : std::uint8_t {
  Arbitration,  ///< the paper's Fig. 1
  Fused,        ///< Kalman filter with online EM bias
};

/// "arbitration" or "fused".
[[nodiscard]] std::string_view to_string(FusionMode mode);
/// Parses "arbitration" or "fused"; the error names the text.
[[nodiscard]] Result<FusionMode> parse_fusion_mode(std::string_view text);

/// Settings of the estimators (lengths mm, times s).
struct FusionOptions {
  FusionMode mode = FusionMode::Fused;
  ArbitrationOptions limits;  ///< current ages, error limit, missing time (both modes)
  PoseFilterOptions filter;
  EmBiasOptions bias;
  /// k: a per-axis sigma times this is the 3-D bound (sqrt of chi^2_3 at 0.999).
  double bound_sigmas = 4.03;
  /// Systematic error the static correction may leave (mm): EM corrected without an online
  /// bias, where the calibration has no local error map. Set it from the calibration (its
  /// cross-validated p95); the paper's arbitration uses it everywhere.
  double calibration_allowance_mm = 1.5;
  double handover_s = 0.3;  ///< a hand-over step is spread over this (s, >= 0)
  /// A measurement whose normalised innovation squared (6 dof) exceeds this is not fused.
  double gate_nis = 40.0;
  /// The same for EM while the optics are current (chi^2_6 at 0.99): EM only smooths then.
  double gate_nis_with_optical = 16.8;
  /// A hand-over step larger than this is not smoothed (mm): the output was wrong, it jumps.
  double max_handover_mm = 1.0;
  /// A filter whose EM measurements have all failed the gate this long restarts from EM (s).
  double em_reset_after_s = 0.25;
  /// Per-axis optical orientation noise (rad): the simulated or-case trackers' (0.008 and
  /// 0.010 rad RMS for its 4-LED reference and 16-LED stylus).
  double optical_sigma_rad = 0.005;
  /// With the optics current, an EM pose is fused with its noise plus this per-axis sigma
  /// (mm): its systematic error may change between two optical frames (a distorter moves),
  /// so it only smooths the optical track instead of pulling it.
  double em_systematic_sigma_mm = 0.5;
  /// How long the filter's recent prediction misses weigh in the bound of a pose predicted
  /// beyond its last optical frame (s, > 0): the miss decays as exp(-dt / this).
  double prediction_memory_s = 2.0;
  /// Added to EM's systematic bound (held bias or calibration allowance) while the optics do
  /// not see the tool (mm, >= 0): what the calibration measured its bound to miss in
  /// held-out occlusions of its run (`field::BoundCoverage`).
  double em_systematic_extra_mm = 0.0;
  /// How far the time a measurement is stamped with may lie from when it was taken, at the
  /// bound's confidence (s, >= 0): the stated optical latency's uncertainty, the EM latency's
  /// (measured against the optical) and both devices' jitter. A tool moving at v mm/s is
  /// off by up to v times this, which the bound carries.
  double time_bound_s = 0.0;
};

/// Checks every field (the message names it).
[[nodiscard]] Result<void> validate(const FusionOptions& options);

/// Counters of one estimator.
struct ToolEstimatorStats {
  std::uint64_t optical = 0;          ///< optical measurements given
  std::uint64_t optical_fused = 0;    ///< fused into the filter (fused mode)
  std::uint64_t em = 0;               ///< EM measurements given
  std::uint64_t em_fused = 0;
  std::uint64_t em_distorted = 0;     ///< flagged by a detector
  std::uint64_t em_gated = 0;         ///< refused by the innovation gate
  std::uint64_t filter_restarts = 0;  ///< restarts from the optics or from EM
  std::uint64_t too_late = 0;         ///< measurements older than the filter's lag allowance
};

/// The estimator of one tool (see the file comment). Allocation-free.
class ToolEstimator {
 public:
  ToolEstimator(std::uint32_t tool, const FusionOptions& options);

  /// An optical measurement at `t_s`: `status` Ok with the pose and its per-axis sigma (mm),
  /// or not Ok (not seen).
  void on_optical(double t_s, const Pose& T_ref_tool, TrackingStatus status, double sigma_mm);
  /// An EM measurement of the tool (`EmToolMeasurer`).
  void on_em(const EmToolMeasurement& m);
  /// The pose to serve at `t_s` (not earlier than the measurements given).
  [[nodiscard]] ToolPose serve(double t_s);
  /// The field changed at `t_s` where another tool saw it: a bias held from before is not
  /// trusted (`EmBiasTracker::distrust`). If the optics see the tool now and `new_change`
  /// (the first report of this change), its bias goes on following them but is not held
  /// through an occlusion until observed for `settle_s` since (`EmBiasTracker::resettle`):
  /// a slow change (the table tilting) moves the residual less per frame than a jump, and
  /// the weighted mean lags it.
  void distrust_bias(double t_s, bool new_change);
  /// When this tool last saw the field change (s): its EM flagged by a detector on at least
  /// half its cycles (exponentially weighted over `kFieldChangeTauS`), or its bias jumped;
  /// -inf before any. A detector's lone false alarms (1 % of cycles) are no change.
  [[nodiscard]] double field_changed_s() const { return std::max(distorted_run_s_, bias_.last_jump_s()); }

  [[nodiscard]] const ToolEstimatorStats& stats() const { return stats_; }
  [[nodiscard]] const EmBiasTracker& bias() const { return bias_; }
  [[nodiscard]] const PoseFilter& filter() const { return filter_; }

 private:
  struct EmRecord {
    double t_s = 0.0;
    Pose T_ref_tool;
    double sigma_mm = 0.0;
    double calibration_error_mm = 0.0;  ///< local calibration error (mm); NaN: not known
  };
  static constexpr std::size_t kHistory = 8;
  /// Time constant of the share of flagged EM cycles that counts as a change of the field (s).
  static constexpr double kFieldChangeTauS = 0.1;

  void observe_bias(double t_s, const Pose& T_optical, double sigma_optical_mm);
  [[nodiscard]] double em_systematic_mm(double t_s) const;
  /// The part of `em_systematic_mm` that comes from the calibration's local error (mm).
  [[nodiscard]] double em_local_error_mm() const;
  [[nodiscard]] ToolPose serve_fused(double t_s);
  void restart_filter(double t_s, const Pose& T, double sigma_mm, double sigma_rad);

  std::uint32_t tool_;
  FusionOptions options_;
  PoseFilter filter_;
  EmBiasTracker bias_;
  ToolEstimatorStats stats_;

  // Newest measurements (arbitration candidates, ages, flags).
  Candidate optical_, em_;
  double optical_sigma_mm_ = 0.1;
  TrackingStatus em_status_ = TrackingStatus::Missing;
  double distorted_share_ = 0.0;  ///< weighted share of recent EM cycles a detector flagged
  double distorted_run_s_ = -std::numeric_limits<double>::infinity();  ///< when it was last >= 1/2
  double em_sigma_mm_ = std::numeric_limits<double>::infinity();
  bool optical_known_ = false;  ///< the tool has been measured optically (it has LEDs)

  // Fused mode.
  std::array<EmRecord, kHistory> history_{};  ///< newest raw EM poses (ring), for the bias
  std::size_t history_count_ = 0, history_next_ = 0;
  bool pending_bias_ = false;  ///< an optical pose newer than every EM pose waits for one
  double pending_t_s_ = 0.0;
  Pose pending_T_;
  double pending_sigma_mm_ = 0.0;
  double last_optical_fused_s_ = -std::numeric_limits<double>::infinity();
  /// How badly the filter predicted the recent optical frames: the excess of each frame's
  /// innovation over its noise, over the prediction time squared (mm/s^2), the largest
  /// recently (it decays with `prediction_memory_s`), and when it was last raised.
  double prediction_miss_mm_s2_ = 0.0;
  double prediction_miss_t_s_ = -std::numeric_limits<double>::infinity();
  double last_em_fused_s_ = -std::numeric_limits<double>::infinity();
  double em_gated_since_s_ = std::numeric_limits<double>::quiet_NaN();
  bool em_fused_with_bias_ = false;  ///< the last fused EM pose was bias-corrected
  Eigen::Vector3d p_em_last_mm_ = Eigen::Vector3d::Zero();  ///< raw EM position of the last fused EM pose
  double local_error_last_mm_ = std::numeric_limits<double>::quiet_NaN();  ///< L(p) of the last fused EM pose
  double local_error_seen_mm_ = std::numeric_limits<double>::quiet_NaN();  ///< L(p) at the last bias observation
  bool restarted_ = false;  ///< the filter restarted since the last serve

  // Hand-over.
  bool served_ = false;
  Source last_source_ = Source::None;
  double last_t_s_ = 0.0;
  Pose last_pose_;
  Eigen::Vector3d offset_p_mm_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d offset_r_rad_ = Eigen::Vector3d::Zero();
  double offset_t_s_ = 0.0;
};

}  // namespace hybridtrack::fusion
