#pragma once
/// The device's own word: EM trackers report how well the measured field fitted their
/// model (NDI Aurora's error or "indicator" value; the simulator's field-fit residual). A
/// distorter bends the field away from the model and raises the figure. Not in the paper.
/// Works without a geometry or an optical pose, but only for devices that give the figure.

#include <memory>
#include <span>
#include <string_view>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/detection/body_snapshot.hpp"
#include "hybridtrack/detection/detector.hpp"

namespace hybridtrack::detection {

/// Fires when a sensor's `SensorReading::device_quality` exceeds a threshold.
///
/// Unit: dimensionless. In the simulator `device_quality` is the solver's relative field-fit
/// residual ||S - S_model||_F / ||S||_F of the 3x3 coupling matrix at the solved pose
/// (`sim::EmSolveReport::field_residual`; ~0.001 at 305 mm and ~0.007 at 600 mm without
/// distorters, ~0.035 with a 150 x 10 mm steel rod 70 mm from a sensor at 305 mm). A real
/// device's figure has the device's own scale (check its manual); learn the threshold for it.
///
/// Statistic: the largest finite `device_quality` over the valid sensors (NaN and +-inf mean
/// "no figure" and are skipped). Threshold: a fixed value (the `ThresholdPolicy::fixed` of
/// the other detectors) or one learned from distortion-free data with `learn_threshold`;
/// there is no noise model for it. Fires when statistic > threshold. Not evaluated when no
/// valid sensor has a finite figure. `error_estimate_mm` is NaN.
class DeviceQualityDetector final : public Detector {
 public:
  /// `threshold`: the largest distortion-free figure (the figure's unit); must be finite.
  [[nodiscard]] static Result<std::unique_ptr<DeviceQualityDetector>> create(double threshold);

  /// The empirical (1 - false_alarm_rate) quantile of distortion-free figures (nearest rank:
  /// the ceil((1 - alpha) n)-th smallest), so at most a fraction alpha of them exceed it.
  /// Pass values of the statistic (each snapshot's largest figure) for a per-snapshot rate;
  /// per-sensor figures give a per-sensor rate. Fails when false_alarm_rate is outside
  /// (0, 1), on fewer than ceil(10 / false_alarm_rate) samples (so at least 10 lie above
  /// the quantile), or on a non-finite sample.
  [[nodiscard]] static Result<double> learn_threshold(std::span<const double> distortion_free_quality,
                                                      double false_alarm_rate);

  /// "device-quality".
  [[nodiscard]] std::string_view name() const override { return "device-quality"; }
  /// "" (dimensionless).
  [[nodiscard]] std::string_view unit() const override { return ""; }
  /// Judges one snapshot (any frame: positions are not used); allocation-free.
  [[nodiscard]] Decision evaluate(const BodySnapshot& snapshot) override;
  /// The threshold in use.
  [[nodiscard]] double threshold() const { return threshold_; }

 private:
  explicit DeviceQualityDetector(double threshold) : threshold_(threshold) {}
  double threshold_;
};

}  // namespace hybridtrack::detection
