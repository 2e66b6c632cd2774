#include "hybridtrack/fusion/em_input.hpp"

namespace hybridtrack::fusion {

EmSensorInput corrected_em_input(const field::EmCorrector& corrector, TrackingStatus device_status,
                                 const Eigen::Vector3d& p_em_mm, const Eigen::Quaterniond* q_em_sensor,
                                 double device_quality) {
  EmSensorInput in;
  if (device_status != TrackingStatus::Ok) {
    in.status = device_status;
    return in;
  }
  const field::CorrectedReading c = corrector.correct(p_em_mm, q_em_sensor);
  in.status = c.status;  // Ok, OutOfVolume (dropped: no position) or Invalid (non-finite)
  in.reading.valid = c.has_position;
  in.reading.p_mm = c.p_opt_mm;
  in.reading.has_orientation = c.has_orientation;
  in.reading.q = c.q_opt_sensor;
  in.reading.range_mm = p_em_mm.norm();
  in.reading.device_quality = device_quality;
  in.calibration_error_mm = c.local_error_mm;
  return in;
}

EmSensorInput corrected_em_input(const field::EmCorrector& corrector, const Sample& sample) {
  const Eigen::Quaterniond q_em = sample.pose.rotation();
  return corrected_em_input(corrector, sample.status, sample.pose.translation(), &q_em, sample.device_quality);
}

}  // namespace hybridtrack::fusion
