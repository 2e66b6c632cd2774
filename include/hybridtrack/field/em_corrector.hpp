#pragma once
/// Applies a calibration to EM readings: the static field correction (paper eq. 3,
/// P'_mag = R (P_mag + Delta(P_mag)) + T) and, where the model supports it, the orientation
/// correction R_opt_sensor = R (exp(r(P_mag)) R_em_sensor). Readings outside the calibrated
/// volume are flagged `OutOfVolume` and passed registered-but-uncorrected or dropped, per the
/// calibration's policy; they are never extrapolated. Allocation-free and thread-safe.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <limits>
#include <memory>

#include "hybridtrack/core/tracking_status.hpp"
#include "hybridtrack/field/calibration.hpp"

namespace hybridtrack::field {

/// One corrected reading, in the optical frame.
struct CorrectedReading {
  TrackingStatus status = TrackingStatus::Invalid;  ///< Ok, OutOfVolume, or Invalid (non-finite input)
  bool has_position = false;                        ///< false when dropped or invalid
  Eigen::Vector3d p_opt_mm = Eigen::Vector3d::Zero();  ///< sensor position, optical frame (mm)
  bool has_orientation = false;                     ///< an orientation was given and not dropped
  Eigen::Quaterniond q_opt_sensor = Eigen::Quaterniond::Identity();  ///< R_opt_sensor
  bool position_corrected = false;     ///< the field model was applied to the position
  bool orientation_corrected = false;  ///< the model's rotation correction was applied
  /// The calibration's local held-out error where the position was corrected (mm,
  /// `LocalErrorMap::at`); NaN when not corrected or the calibration has no map.
  double local_error_mm = std::numeric_limits<double>::quiet_NaN();
};

/// Corrects readings with one calibration (shares its model).
class EmCorrector {
 public:
  explicit EmCorrector(const Calibration& calibration);

  /// Corrects an EM reading: position `p_em` (EM frame, mm) and optionally the sensor
  /// orientation `q_em_sensor` (nullptr: position only).
  [[nodiscard]] CorrectedReading correct(const Eigen::Vector3d& p_em,
                                         const Eigen::Quaterniond* q_em_sensor = nullptr) const;

  /// Whether `p_em` counts as inside the calibrated volume (false without a model).
  [[nodiscard]] bool inside(const Eigen::Vector3d& p_em) const;

 private:
  Pose T_opt_em_;
  std::shared_ptr<const FieldModel> model_;
  std::shared_ptr<const LocalErrorMap> local_error_;  ///< null: no map
  double margin_mm_ = 0.0;
  OutOfVolumePolicy policy_ = OutOfVolumePolicy::PassUncorrected;
};

}  // namespace hybridtrack::field
