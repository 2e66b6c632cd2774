#pragma once
/// EM sample -> corrected sensor reading: the one conversion the fusion engine, the detection
/// experiment and `detect --in` share, so that every consumer applies the same rule to
/// readings outside the calibrated volume.
///
/// Rule. A device sample that is not `Ok` gives no reading (its status is kept). An `Ok` one
/// is corrected by the calibration (paper eq. 3): inside the volume it is `Ok`; outside it is
/// `OutOfVolume` and, under the `pass` policy, a registered-but-uncorrected reading that may
/// pose the tool (whose pose then is not `Ok`) but that the detectors do not judge: their
/// thresholds are for corrected readings, and a snapshot mixing corrected and uncorrected
/// readings differs by the static distortion itself. Under `drop` it gives no reading. The
/// range is the sensor's distance from the emitter (the EM frame's origin). Allocation-free.

#include <limits>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "hybridtrack/core/sample.hpp"
#include "hybridtrack/core/tracking_status.hpp"
#include "hybridtrack/detection/body_snapshot.hpp"
#include "hybridtrack/field/em_corrector.hpp"

namespace hybridtrack::fusion {

/// One sensor's corrected reading, as the engine hands it over.
struct EmSensorInput {
  /// Ok: corrected inside the calibrated volume; OutOfVolume: registered but not corrected;
  /// anything else: no usable position.
  TrackingStatus status = TrackingStatus::Invalid;
  detection::SensorReading reading;  ///< position/orientation in the reference frame, range, device quality
  /// The calibration's local error where the reading was corrected (mm,
  /// `field::CorrectedReading::local_error_mm`); NaN: not known.
  double calibration_error_mm = std::numeric_limits<double>::quiet_NaN();
};

/// A reading given as position `p_em_mm` (EM frame, mm), optional orientation `q_em_sensor`
/// (nullptr: position only), the device's status and quality figure (NaN: none).
[[nodiscard]] EmSensorInput corrected_em_input(const field::EmCorrector& corrector, TrackingStatus device_status,
                                               const Eigen::Vector3d& p_em_mm, const Eigen::Quaterniond* q_em_sensor,
                                               double device_quality);

/// A device sample (T_em_sensor, status, quality).
[[nodiscard]] EmSensorInput corrected_em_input(const field::EmCorrector& corrector, const Sample& sample);

/// The reading may pose the tool: corrected, or registered but outside the volume.
[[nodiscard]] inline bool poses_tool(const EmSensorInput& in) {
  return in.reading.has_position() && (in.status == TrackingStatus::Ok || in.status == TrackingStatus::OutOfVolume);
}

/// The detectors judge the reading: corrected inside the calibrated volume.
[[nodiscard]] inline bool judged_by_detectors(const EmSensorInput& in) {
  return in.reading.has_position() && in.status == TrackingStatus::Ok;
}

}  // namespace hybridtrack::fusion
