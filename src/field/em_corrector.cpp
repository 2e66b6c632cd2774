#include "hybridtrack/field/em_corrector.hpp"

#include <memory>

#include "hybridtrack/field/cross_validation.hpp"

namespace hybridtrack::field {

EmCorrector::EmCorrector(const Calibration& calibration)
    : T_opt_em_(calibration.T_opt_em),
      model_(calibration.model),
      local_error_(calibration.local_error.empty() ? nullptr
                                                   : std::make_shared<const LocalErrorMap>(calibration.local_error)),
      margin_mm_(calibration.volume_margin_mm),
      policy_(calibration.out_of_volume) {}

bool EmCorrector::inside(const Eigen::Vector3d& p_em) const {
  return model_ != nullptr && model_->volume().contains(p_em, margin_mm_);
}

CorrectedReading EmCorrector::correct(const Eigen::Vector3d& p_em, const Eigen::Quaterniond* q_em_sensor) const {
  CorrectedReading out;
  if (!p_em.allFinite() || (q_em_sensor != nullptr && !q_em_sensor->coeffs().allFinite())) return out;  // Invalid
  const Eigen::Quaterniond q_em = q_em_sensor != nullptr ? q_em_sensor->normalized() : Eigen::Quaterniond::Identity();
  if (model_ == nullptr) {  // registration only: eq. (1)
    out.status = TrackingStatus::Ok;
    out.has_position = true;
    out.p_opt_mm = T_opt_em_ * p_em;
    out.has_orientation = q_em_sensor != nullptr;
    out.q_opt_sensor = T_opt_em_.rotation() * q_em;
    return out;
  }
  if (!inside(p_em)) {
    out.status = TrackingStatus::OutOfVolume;
    if (policy_ == OutOfVolumePolicy::Drop) return out;
    out.has_position = true;
    out.p_opt_mm = T_opt_em_ * p_em;
    out.has_orientation = q_em_sensor != nullptr;
    out.q_opt_sensor = T_opt_em_.rotation() * q_em;
    return out;
  }
  out.status = TrackingStatus::Ok;
  out.has_position = true;
  out.p_opt_mm = T_opt_em_ * (p_em + model_->position_offset(p_em));  // eq. (3)
  out.position_corrected = true;
  if (local_error_ != nullptr) out.local_error_mm = local_error_->at(p_em);
  if (q_em_sensor != nullptr) {
    out.has_orientation = true;
    if (model_->corrects_orientation()) {
      out.q_opt_sensor = T_opt_em_.rotation() * corrected_orientation(model_->rotation_correction(p_em), q_em);
      out.orientation_corrected = true;
    } else {
      out.q_opt_sensor = T_opt_em_.rotation() * q_em;
    }
  }
  return out;
}

}  // namespace hybridtrack::field
