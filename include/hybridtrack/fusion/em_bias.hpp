#pragma once
/// Online EM bias of one tool: while the optical tracker sees the tool, the residual between
/// its optical pose and its corrected EM pose (both T_ref_tool) is tracked and later applied
/// to the EM pose during an occlusion. It absorbs what the static field correction leaves
/// and what changed since the calibration (a tray put down, the table tilted), as long as it
/// does not change while the optics are blocked.
///
/// Model: locally rigid. The residual transform from the EM pose to the optical pose of the
/// tool, in the reference frame: rotation B = R_opt R_em^T and, at the anchor a (the mean EM
/// position of the observations), position residual b = p_opt - p_em; b, B and a are
/// exponentially weighted means with time constant tau. Corrected EM:
///   R = B R_em,  p = p_em + b + (B - I)(p_em - a),
/// exact for a registration error (the emitter moved: a rigid change) and first order for a
/// smooth field distortion.
///
/// Error bound of the held bias at time t and EM position p (mm), when it is trusted:
///   k sigma_b + |db/dt| tau + drift (t - t_last) + (g + s) |p - p_last|
/// sigma_b: per-axis sigma of the mean, from the weighted variance of the residuals about it;
/// |db/dt| tau: the mean's lag behind a changing bias; drift: a slow change in time; the last
/// term: how much the model's prediction changes per mm the tool moves away from where it was
/// last seen. s is measured while the optics see the tool: each time the tool has moved
/// `gradient_baseline_mm` (within `gradient_window_s`) since a reference point, the model then and now are
/// compared at the new position, |pred_now(p) - pred_then(p)| / |p - p_then| (the error a
/// held model would have made there), and s is `gradient_sigmas` times the largest recent
/// such slope (it rises at once and halves its excess per measurement). Before a
/// measurement s = |b| / L: a large bias comes from a nearby distorter, whose field
/// changes over about L. t_last and p_last: the last optical observation.
///
/// A change seen elsewhere (`distrust`): another tool saw the field change after this bias
/// was last observed; the bias is not trusted until it has restarted from new observations
/// and settled again. A change reported while the optics see the tool (`resettle`) leaves
/// the mean, which goes on following the residuals, but it is `settling` until it has been
/// observed for `settle_s` since: a slow change (the table tilting over 5 s) moves the
/// residual by less than a jump per frame, and the weighted mean lags it. A bias the optics
/// lose while it is settling is not held (`abandon`): distrusted, it restarts and settles
/// when they see the tool again.
///
/// Sudden change. A residual whose innovation |r - b| is beyond k_jump (per-axis sigma of
/// the innovation) for `jump_count` observations in a row is a jump: the registration may be
/// broken, or a distorter moved. The bias restarts from the new residuals and is not trusted
/// until it has been consistent for `settle_s`.

#include <cstdint>
#include <limits>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/core/pose.hpp"

namespace hybridtrack::fusion {

/// Settings of `EmBiasTracker` (lengths mm, times s).
struct EmBiasOptions {
  double time_constant_s = 0.3;        ///< tau of the weighted mean
  double bound_sigmas = 4.0;           ///< k: multiples of sigma_b in the bound
  double jump_sigmas = 5.0;            ///< k_jump: an innovation beyond this many sigmas is unusual
  double calm_sigmas = 2.0;            ///< an innovation within this many sigmas is calm
  int jump_count = 3;                  ///< that many unusual residuals in a row are a jump
  double settle_s = 1.0;               ///< after a jump (or at start), consistent for this long before trusted
  double drift_mm_s = 0.02;            ///< assumed drift of a held bias (mm per s)
  double gradient = 0.005;             ///< g: bias change per mm moved, floor (mm/mm)
  double length_scale_mm = 100.0;      ///< L: before a measured slope, a bias of |b| changes by about |b| over L
  double gradient_baseline_mm = 30.0;  ///< motion between two slope measurements (mm)
  double gradient_window_s = 2.0;      ///< ... within this time (s); else the reference point restarts
  double gradient_sigmas = 2.0;        ///< safety factor on the measured slope
};

/// Checks the options (finite, > 0; jump_count >= 1); the message names the field.
[[nodiscard]] Result<void> validate(const EmBiasOptions& options);

/// What one observation found.
struct BiasObservation {
  bool jump = false;            ///< this observation completed a jump
  double innovation_mm = 0.0;   ///< |r - b| before the update (mm)
  double innovation_sigmas = 0.0;  ///< that over the innovation's per-axis sigma
};

/// The online bias of one tool (see the file comment). Fixed size, allocation-free.
class EmBiasTracker {
 public:
  explicit EmBiasTracker(const EmBiasOptions& options = {}) : options_(options) {}

  /// One residual: optical and EM poses of the tool at the same time `t_s`, each with its
  /// per-axis position sigma (mm).
  BiasObservation observe(double t_s, const Pose& T_ref_tool_optical, const Pose& T_ref_tool_em,
                          double sigma_optical_mm, double sigma_em_mm);

  /// Forgets the bias (e.g. when the calibration changes).
  void reset();
  /// The field changed at `t_s` where another tool saw it: a bias last observed before then
  /// is no longer trusted (`distrusted`) until it has restarted and settled; one observed
  /// since is kept.
  void distrust(double t_s);
  /// The field changed at `t_s` while the optics see the tool: the mean may still lag the
  /// change, so it is `settling` until it has been observed for `settle_s` since.
  void resettle(double t_s);
  /// A change was reported less than `settle_s` of observations ago (`resettle`): the bias
  /// may correct EM while the optics see the tool, but is not held through an occlusion.
  [[nodiscard]] bool settling() const { return started_ && last_t_s_ - change_seen_s_ < options_.settle_s; }
  /// The optics lost the tool while the bias was settling: it is not held but `distrusted`,
  /// and restarts from the next observation.
  void abandon();
  /// Distrusted by a change seen elsewhere and not yet settled again.
  [[nodiscard]] bool distrusted() const { return distrusted_; }

  /// The bias has settled: it can correct EM poses.
  [[nodiscard]] bool trusted() const { return trusted_; }
  /// Observations so far (since reset).
  [[nodiscard]] std::uint64_t observations() const { return observations_; }
  /// Jumps so far (since reset).
  [[nodiscard]] std::uint32_t jumps() const { return jumps_; }
  /// The last observation was unusual (an innovation beyond k_jump sigmas): a jump may be starting.
  [[nodiscard]] bool unusual() const { return unusual_in_row_ > 0; }
  /// The last observation's innovation was within `calm_sigmas`: the bias is steady.
  [[nodiscard]] bool calm() const { return last_innovation_sigmas_ <= options_.calm_sigmas; }
  /// Time of the last jump (s); -inf before any.
  [[nodiscard]] double last_jump_s() const { return last_jump_s_; }
  /// Time of the last observation (s).
  [[nodiscard]] double last_observation_s() const { return last_t_s_; }

  /// The position bias b (mm) and rotation bias (rotation vector, rad).
  [[nodiscard]] const Eigen::Vector3d& position_mm() const { return b_p_; }
  [[nodiscard]] const Eigen::Vector3d& rotation_rad() const { return b_r_; }

  /// The EM pose with the bias applied (unchanged when there is no observation yet).
  [[nodiscard]] Pose apply(const Pose& T_ref_tool_em) const;
  /// The residual the model predicts at EM position `p_em_mm`: b + (B - I)(p - a) (mm).
  [[nodiscard]] Eigen::Vector3d predicted_residual(const Eigen::Vector3d& p_em_mm) const;
  /// The measured spatial slope of the model's prediction (mm/mm); NaN before the first.
  [[nodiscard]] double measured_slope() const { return slope_; }
  /// Bound on the error of the held bias at `t_s` for an EM pose at `p_em_mm` (mm); +inf
  /// when not trusted.
  [[nodiscard]] double bound_mm(double t_s, const Eigen::Vector3d& p_em_mm) const;

 private:
  void restart(double t_s, const Eigen::Vector3d& r_p, const Eigen::Vector3d& r_r);
  /// Updates the measured slope with the EM position `p_em_mm` of an observation.
  void measure_slope(double t_s, const Eigen::Vector3d& p_em_mm);

  EmBiasOptions options_;
  bool started_ = false;
  bool trusted_ = false;
  bool distrusted_ = false;
  std::uint64_t observations_ = 0;
  std::uint32_t jumps_ = 0;
  int unusual_in_row_ = 0;
  double last_innovation_sigmas_ = 0.0;
  double settled_since_s_ = 0.0;
  double last_t_s_ = 0.0;
  double last_jump_s_ = -std::numeric_limits<double>::infinity();
  double change_seen_s_ = -std::numeric_limits<double>::infinity();  ///< the newest `resettle`
  Eigen::Vector3d b_p_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d b_r_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d rate_mm_s_ = Eigen::Vector3d::Zero();  ///< weighted mean of db/dt
  double var_mm2_ = 0.0;         ///< weighted per-axis variance of the residuals about b
  double weight_sum_sq_ = 0.0;   ///< sum of squared normalised weights (effective 1/n of the mean)
  Eigen::Vector3d p_last_mm_ = Eigen::Vector3d::Zero();  ///< EM position at the last observation
  Eigen::Vector3d anchor_mm_ = Eigen::Vector3d::Zero();  ///< a: weighted mean EM position of the observations
  // The slope measurement: the model at a reference point, and the slope so far.
  bool ref_valid_ = false;
  double ref_t_s_ = 0.0;
  Eigen::Vector3d ref_p_mm_ = Eigen::Vector3d::Zero(), ref_b_p_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d ref_b_r_ = Eigen::Vector3d::Zero(), ref_anchor_mm_ = Eigen::Vector3d::Zero();
  double slope_ = std::numeric_limits<double>::quiet_NaN();
};

}  // namespace hybridtrack::fusion
