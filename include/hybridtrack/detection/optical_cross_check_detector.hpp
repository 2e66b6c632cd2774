#pragma once
/// Optical cross-check: while the optical tracker sees the body, the EM readings must agree
/// with where the optical pose puts the sensors. A direct measurement of the current EM
/// distortion (not in the paper, whose only detector is the sensor-pair distance of eq. 4;
/// the paper's hybrid loop, section 2.4, runs both trackers at once, which makes it possible).

#include <Eigen/Core>
#include <cstddef>
#include <limits>
#include <memory>
#include <string_view>
#include <vector>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/detection/body_snapshot.hpp"
#include "hybridtrack/detection/detector.hpp"
#include "hybridtrack/detection/noise_model.hpp"

namespace hybridtrack::detection {

/// Settings of `OpticalCrossCheckDetector`.
struct OpticalCrossCheckOptions {
  NoiseModel noise;           ///< EM jitter per axis as a function of range (mm)
  ThresholdPolicy threshold;  ///< fixed mm, or a false-alarm rate per snapshot
  /// Per-axis sigma of the optical pose's error at the body's sensor points (mm), >= 0.
  double optical_sigma_mm = 0.1;
  /// A bias allowance added to every noise-model threshold (mm), >= 0: the residual of the
  /// field correction and registration that brought the readings into the optical frame
  /// (what remains on distortion-free data). 0: the calibration is taken as exact.
  double calibration_residual_mm = 0.0;
  /// Weight lambda in (0, 1] of the smoothed part (an exponentially weighted mean of each
  /// sensor's error vector); 1: no smoothed part, every snapshot judged on its own.
  double smoothing = 1.0;
  /// The smoothed part starts again after a gap longer than this (s), finite and > 0.
  double max_gap_s = 0.1;
};

/// Compares each valid EM reading with the optical prediction.
///
/// The snapshot frame must be the optical frame (readings field-corrected and registered,
/// `BodySnapshot::T_frame_body_optical` = T_opt_body). Sensor i is predicted at
/// `T_opt_body * p_sensor_in_body_i` and its error is e_i = |x_i - predicted_i| (mm).
///
/// Statistic and threshold. Noise-model mode: a distortion-free e_i is the norm of a
/// 3-D Gaussian with per-axis sigma_i = sqrt(sigma_em(range_i)^2 + optical_sigma_mm^2),
/// i.e. e_i / sigma_i is chi-distributed with 3 degrees of freedom, plus at most
/// `calibration_residual_mm` of bias. With m valid sensors each gets the Sidak share
/// alpha' = 1 - (1 - alpha)^(1/m) and the threshold
///   t_i = sqrt(chi2_{1-alpha'}(3)) sigma_i + calibration_residual_mm,
/// so P(some e_i > t_i) = alpha when the sensors' errors are independent, and <= alpha
/// when they share the optical pose's error (the events {e_i <= t_i} are symmetric convex
/// sets of one Gaussian vector: Royen's Gaussian correlation inequality). Fixed mode:
/// t_i = `ThresholdPolicy::fixed` for every sensor.
/// The detector fires when some e_i > t_i. `statistic` and `threshold` are e_k and t_k of
/// the sensor k with the largest e_i / t_i (or |m_k| and its threshold when the smoothed
/// part's ratio is the largest, below), so `distorted == statistic > threshold` (in fixed
/// mode k is the sensor with the largest error). `error_estimate_mm` is the largest
/// e_i over the valid sensors: the measured distortion, which can exceed `statistic` when
/// the sensors' thresholds differ.
///
/// Smoothed part (`smoothing` lambda < 1; not in fixed mode). A distorter bends the field
/// for many cycles, the noise changes every cycle: per sensor the mean
/// m_i <- (1 - lambda) m_i + lambda (x_i - predicted_i) (started at the first error vector)
/// keeps the bias and shrinks the EM noise's variance by f_i, f <- (1 - lambda)^2 f +
/// lambda^2 from f = 1 (to lambda / (2 - lambda), 0.11 at lambda = 0.2). It fires when
/// |m_i| > sqrt(chi2_{1-alpha'}(3)) sqrt(f_i sigma_em(range_i)^2 + optical_sigma_mm^2) +
/// calibration_residual_mm. The optical part of the variance is not shrunk (the optical
/// frames are fewer than the EM cycles and interpolated: its true share is smaller, so
/// the threshold is conservative). The two parts share alpha (alpha / 2 each, a union
/// bound); the raw part still answers at once when a large error appears, the smoothed
/// part sees smaller steady ones (about 1 mm instead of 1.7 mm at 305 mm). The mean starts
/// again after a gap (no optical pose or no valid reading of that sensor for longer than
/// max_gap_s, or a time that does not increase) and after `reset()`.
///
/// Causal use. A snapshot with `t_optical_s` (an optical frame older than the EM cycle) is
/// judged on `sensors_at_optical`, the EM readings interpolated to the frame's time, so
/// only data from before the cycle is used and neither side is extrapolated. One frame
/// gives one decision: later snapshots with the same `t_optical_s` get it again (held until
/// the next frame) without updating the smoothed part.
///
/// Not evaluated without an optical pose, without a valid sensor (valid and finite
/// position), or when the snapshot's sensor count differs from the body's. A valid reading
/// whose `range_mm` is missing gets the noise model's floor (the strictest threshold).
class OpticalCrossCheckDetector final : public Detector {
 public:
  /// Validates the body (at least one sensor, one finite position per sensor name) and the
  /// options (finite values, sigmas > 0, rates in (0, 1)); precomputes the quantiles.
  [[nodiscard]] static Result<std::unique_ptr<OpticalCrossCheckDetector>> create(
      const RigidBody& body, const OpticalCrossCheckOptions& options = {});

  /// "optical-cross-check".
  [[nodiscard]] std::string_view name() const override { return "optical-cross-check"; }
  /// "mm".
  [[nodiscard]] std::string_view unit() const override { return "mm"; }
  /// Judges one snapshot (optical frame); allocation-free. Snapshots must come in time
  /// order when smoothing.
  [[nodiscard]] Decision evaluate(const BodySnapshot& snapshot) override;
  /// Forgets the smoothed means.
  void reset() override;

 private:
  /// The smoothed error of one sensor.
  struct Smoothed {
    bool active = false;
    double t_s = 0.0;                               ///< time of the last update
    Eigen::Vector3d mean_mm = Eigen::Vector3d::Zero();  ///< m_i (mm)
    double variance_factor = 1.0;                   ///< f_i
  };
  Decision judge(const BodySnapshot& snapshot);

  OpticalCrossCheckDetector(std::vector<Eigen::Vector3d> p_sensor_in_body_mm, const OpticalCrossCheckOptions& options,
                            std::vector<double> chi3_root_by_count);

  std::vector<Eigen::Vector3d> p_sensor_in_body_mm_;
  OpticalCrossCheckOptions options_;
  /// sqrt(chi2_{1-alpha'}(3)) for m = index valid sensors (index 0 unused; empty in fixed mode).
  std::vector<double> chi3_root_by_count_;
  std::vector<Smoothed> smoothed_;  ///< per sensor; sized in the factory
  double held_t_optical_s_ = std::numeric_limits<double>::quiet_NaN();  ///< frame of `held_`
  Decision held_;  ///< the decision on that optical frame
};

}  // namespace hybridtrack::detection
