#pragma once
/// One tool's pose from its EM sensors at one EM cycle: corrected sensor readings (reference
/// frame) -> the tool pose, its noise, and the detectors' verdict.
///
/// Pose. Three or more sensors with positions: the weighted rigid fit of the sensor layout
/// (`registration::fit_rigid_weighted`, weights 1 / sigma_i^2 from the noise model). Fewer:
/// the pose of the sensor nearest the emitter that has an orientation (only when the layout
/// gives the sensors' orientations on the tool),
/// T_ref_tool = T_ref_sensor T_tool_sensor^-1.
///
/// Noise (per axis, at the tool origin). Fit: sigma^2 = (1 / sum w_i) (1 + d^2 / s^2), d the
/// origin's distance from the weighted centroid, s^2 the weighted mean squared spread of the
/// layout; rotation sigma^2 = 3 / (2 sum_i w_i |a_i|^2). One sensor: the reading's position
/// sigma with its orientation sigma times the lever arm |t_tool_sensor|.

#include <cstdint>
#include <limits>
#include <memory>
#include <span>
#include <vector>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/core/pose.hpp"
#include "hybridtrack/core/tracking_status.hpp"
#include "hybridtrack/detection/body_snapshot.hpp"
#include "hybridtrack/detection/combined_detector.hpp"
#include "hybridtrack/detection/detector_set.hpp"
#include "hybridtrack/detection/noise_model.hpp"
#include "hybridtrack/fusion/em_input.hpp"

namespace hybridtrack::fusion {

/// The tool pose from one EM cycle.
struct EmToolMeasurement {
  double t_s = 0.0;  ///< measurement time (aligned host clock, s)
  /// Ok; OutOfVolume (a used sensor was not corrected); Distorted (a detector fired);
  /// Missing (no usable sensor) or Invalid (not enough for a pose).
  TrackingStatus status = TrackingStatus::Missing;
  Pose T_ref_tool;  ///< without any online bias
  double sigma_mm = std::numeric_limits<double>::infinity();   ///< per-axis position noise at the tool origin (mm)
  double sigma_rad = std::numeric_limits<double>::infinity();  ///< per-axis rotation noise (rad)
  std::uint32_t reasons = 0;  ///< bit k: detector k of the set fired
  std::uint16_t sensors = 0;  ///< sensors used
  /// The largest local calibration error of the sensors used (mm, `EmSensorInput::
  /// calibration_error_mm`), taken for the tool origin as the global figure was; NaN when
  /// any used sensor's is not known.
  double calibration_error_mm = std::numeric_limits<double>::quiet_NaN();

  [[nodiscard]] bool has_pose() const {
    return status == TrackingStatus::Ok || status == TrackingStatus::OutOfVolume ||
           status == TrackingStatus::Distorted;
  }
};

/// Turns one tool's sensor readings into an `EmToolMeasurement`. Not thread-safe (the
/// detectors keep history); allocation-free after `create`.
class EmToolMeasurer {
 public:
  /// `body`: the sensor layout (positions and orientations in the tool frame, as
  /// `T_tool_sensor`); `detectors`: the detector set to judge each cycle (an empty mask: none).
  [[nodiscard]] static Result<EmToolMeasurer> create(const detection::RigidBody& body,
                                                     const detection::DetectorSetOptions& detectors);

  /// The pose from `sensors` (one per body sensor, in order), measured at `t_s`.
  [[nodiscard]] EmToolMeasurement measure(double t_s, std::span<const EmSensorInput> sensors);

  [[nodiscard]] std::size_t sensor_count() const { return p_tool_sensor_.size(); }
  /// The detector set, when there is one.
  [[nodiscard]] const detection::CombinedDetector* detectors() const { return detectors_.get(); }

 private:
  EmToolMeasurer() = default;
  std::vector<Eigen::Vector3d> p_tool_sensor_;
  std::vector<Pose> T_sensor_tool_;
  bool layout_has_orientations_ = false;  ///< the body gives R_tool_sensor: one sensor can pose the tool
  detection::NoiseModel noise_;
  std::unique_ptr<detection::CombinedDetector> detectors_;
  std::vector<detection::SensorReading> readings_;  ///< scratch for the detectors
  std::vector<Eigen::Vector3d> x_;                  ///< scratch: measured positions
  std::vector<double> w_;                           ///< scratch: weights
};

}  // namespace hybridtrack::fusion
