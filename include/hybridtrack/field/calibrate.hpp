#pragma once
/// The calibration pipeline of `hybridtrack calibrate`, for in-process use: the registration
/// of the EM frame into the optical frame (paper eq. 1, p_opt = R p_em + T), the training
/// samples in the EM frame (eq. 2, p_ref = R^T (P_opt - T)), the fit of a static field model
/// and its cross-validated report.

#include <cstddef>
#include <cstdint>
#include <string>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/field/calibration.hpp"
#include "hybridtrack/field/cross_validation.hpp"
#include "hybridtrack/io/calibration_csv.hpp"

namespace hybridtrack::field {

/// Settings of `calibrate` (the `hybridtrack calibrate` options).
struct CalibrateOptions {
  std::string method = "poly";     ///< nearest (paper eqs. 2-3) | trilinear | poly | rbf
  double grid_spacing_mm = 50.0;   ///< nearest/trilinear lattice pitch
  int degree = -1;                 ///< poly: total degree, -1 chosen by cross-validation
  int max_degree = 6;              ///< poly: highest degree tried by the selection
  double lambda = 1e-6;            ///< poly: relative ridge weight
  double smoothing = 1e-3;         ///< rbf: smoothing weight
  std::size_t max_centres = 3000;  ///< rbf: largest number of centres
  int folds = 5;                   ///< k of the k-fold cross-validation (and the poly degree selection)
  double cv_block_mm = 50.0;       ///< cross-validation holds out cubes of this size (mm); 0: single samples
  std::uint64_t seed = 1;          ///< seed of the fold shuffle
  double support_cell_mm = 25.0;   ///< poly/rbf: support-mask cell (mm); 0: the bounding box
  LocalErrorMapOptions local_error;  ///< the map of the held-out errors (`Calibration::local_error`)
  double volume_margin_mm = 5.0;   ///< readings this close outside the volume count as inside (mm), finite, >= 0
  OutOfVolumePolicy out_of_volume = OutOfVolumePolicy::PassUncorrected;
  bool robust = false;      ///< LMedS registration, rejected pairs left out of the fit
  bool orientation = true;  ///< fit the orientation correction when the pairs have orientations
};

/// What `calibrate` produced: the calibration (registration, model, fit report, volume margin,
/// policy; em_device/optical_device/created_utc/source left for the caller) and why it is or
/// is not usable.
struct CalibrationResult {
  /// Without a usable registration only T_opt_em and the registration summary are set (no model).
  Calibration calibration;
  /// False when the registration does not determine T_opt_em: robust, half or more of the pairs
  /// rejected (calibration.registration.rejected); plain, a degenerate layout. Nothing was fitted.
  bool registration_usable = false;

  /// A usable registration and a model whose fit report is usable.
  [[nodiscard]] bool usable() const;
  /// Why it is not usable ("the robust registration is not usable (70 of 125 pairs rejected)",
  /// "the fit report is not usable (non-finite figures)"), empty when usable.
  [[nodiscard]] std::string degeneracy() const;
};

/// Calibrates from `pairs`: registration (eq. 1; SVD, or LMedS with `robust`), samples
/// p_ref = R^T (P_opt - T) (eq. 2; orientations R^T q_opt when present and wanted), the fit of
/// options.method and `cross_validate`. Fails (InvalidArgument) on an unknown method, a margin
/// that is negative or not finite or mismatched orientation counts, and with the stage in
/// front of the message on "registration: ...", "<method> fit: ...", "cross-validation: ...".
/// An undetermined registration or an unusable fit report gives a result that is not `usable()`.
[[nodiscard]] Result<CalibrationResult> calibrate(const io::CalibrationPairs& pairs, const CalibrateOptions& options);

/// The fitter of options.method (for_cv: a lattice fills the nodes a fold holds out). An unknown
/// method gives a fitter that fails with InvalidArgument naming it.
[[nodiscard]] FieldFitter make_field_fitter(const CalibrateOptions& options, bool for_cv);

}  // namespace hybridtrack::field
