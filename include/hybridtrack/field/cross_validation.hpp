#pragma once
/// k-fold cross-validation of static-distortion models (paper 2.4), plus the checks and
/// small helpers every fitted model shares: sample validation, the orientation target
/// r = log(q_ref * q_meas^-1), the bounding volume and the coverage of a volume.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/field/field_model.hpp"

namespace hybridtrack::field {

/// A fitted model that can state its fitted parameters in one line ("degree 4, lambda 1e-06").
/// `cross_validate` copies this into `FitReport::parameters` when the model implements it.
class DescribesParameters {
 public:
  virtual ~DescribesParameters() = default;
  /// The parameters that were fitted or chosen, human-readable, one line.
  [[nodiscard]] virtual std::string parameters() const = 0;
};

/// Checks calibration samples before a fit: at least one sample, as many reference as
/// measured positions, orientations absent or one measured and one reference per sample,
/// every position finite and every quaternion finite with |‖q‖ - 1| <= kTextRotationTolerance.
/// The message names the offending index and value.
[[nodiscard]] Result<void> check_samples(const FieldSamples& samples);

/// The orientation training target of one sample (EM frame, rad): the rotation vector
/// r = log(q_reference * q_measured^-1), angle in [0, pi]. Quaternions are normalised first.
[[nodiscard]] Eigen::Vector3d rotation_offset_rad(const Eigen::Quaterniond& q_reference_em,
                                                  const Eigen::Quaterniond& q_measured_em);

/// Applies an orientation correction r (rotation vector, EM frame, rad) to a measured sensor
/// orientation: exp(r) * q_measured (see `FieldModel::rotation_correction`).
[[nodiscard]] Eigen::Quaterniond corrected_orientation(const Eigen::Vector3d& r_rad,
                                                       const Eigen::Quaterniond& q_measured_em);

/// The axis-aligned bounding box of `points_em` (mm); an empty span gives a zero box.
[[nodiscard]] Volume bounding_volume(const std::vector<Eigen::Vector3d>& points_em);

/// The bounding box of `points_em` with a support mask of cubic cells of `cell_mm`
/// (see `Volume`): a cell is supported when it or one of its 26 neighbours holds a point,
/// or when it lies between such cells along all three axes (the hull's interior, however
/// sparse the samples), so the model is trusted up to about one cell from its samples and
/// not in the empty parts of the box. `cell_mm` <= 0 gives the bounding box alone. Masks are capped at
/// 10^6 cells (the cell is enlarged to fit).
[[nodiscard]] Volume supported_volume(const std::vector<Eigen::Vector3d>& points_em, double cell_mm);

/// Share (0..1) of the cells of a `cells` x `cells` x `cells` subdivision of `volume` that hold
/// at least one of `points_em`; points outside the volume count for nothing. A zero-width
/// axis of the volume is treated as one slab of cells.
[[nodiscard]] double volume_coverage(const std::vector<Eigen::Vector3d>& points_em, const Volume& volume,
                                     int cells = 5);

/// The fold (0..folds-1) of each of `n` samples: a Fisher-Yates shuffle driven by
/// std::mt19937_64(seed) (fully specified by the standard, so the folds are the same on every
/// platform), then position i of the shuffled order goes to fold i % folds. Fold sizes differ
/// by at most one. Requires folds >= 1.
[[nodiscard]] std::vector<int> cv_fold_assignment(std::size_t n, int folds, std::uint64_t seed);

/// The fold of each point for spatially blocked cross-validation: space is cut into cubes
/// of `block_mm` (from the componentwise minimum of the points), the occupied cubes are
/// shuffled as `cv_fold_assignment(cubes, folds, seed)` does with samples, and every point
/// takes its cube's fold. Holding out whole cubes measures how well a model predicts where
/// it has no nearby samples, which per-sample folds on densely sampled sweeps do not: a
/// held-out sample there always has training neighbours a fraction of a millimetre away.
/// Requires block_mm > 0 and folds >= 1; `blocks` (optional) receives the cube count.
[[nodiscard]] std::vector<int> cv_block_fold_assignment(const std::vector<Eigen::Vector3d>& points_em,
                                                        double block_mm, int folds, std::uint64_t seed,
                                                        std::size_t* blocks = nullptr);

/// Fits a model to calibration samples, e.g. `fit_polynomial` with bound options.
using FieldFitter = std::function<Result<std::unique_ptr<FieldModel>>(const FieldSamples&)>;

/// The value of a figure that was not computed (e.g. rotation errors without orientations).
inline constexpr double kNotComputed = std::numeric_limits<double>::quiet_NaN();

/// The quality of a fitted field model. Distances are 3-D Euclidean (mm), angles degrees.
/// A position error is |p_meas + Delta(p_meas) - p_ref|; a rotation error is the angle
/// between exp(r(p_meas)) * q_meas and q_ref.
struct FitReport {
  std::string method;                               ///< FieldModel::method() of the fit on all samples
  std::size_t samples = 0;                          ///< number of calibration samples
  double residual_rms_mm = kNotComputed;            ///< on the training samples, fit on all of them
  double residual_max_mm = kNotComputed;            ///< on the training samples, fit on all of them
  double cv_rms_mm = kNotComputed;                  ///< held-out error over all folds
  double cv_max_mm = kNotComputed;                  ///< held-out error over all folds
  double cv_p95_mm = kNotComputed;                  ///< 95th percentile (nearest rank) of the held-out errors
  int folds = 0;                                    ///< k of the k-fold cross-validation
  double cv_block_mm = 0.0;  ///< > 0: folds were spatial cubes of this size, 0: single samples
  double rotation_residual_rms_deg = kNotComputed;  ///< training rotation error; NaN without orientations
  double rotation_cv_rms_deg = kNotComputed;        ///< held-out rotation error; NaN without orientations
  double coverage = kNotComputed;  ///< share of the cells of a 5x5x5 subdivision of volume() holding a sample
  std::string parameters;          ///< DescribesParameters::parameters() of the full fit ("degree 4, lambda 1e-06")

  /// True when every error figure and the coverage are finite and a cross-validation with at
  /// least two folds was run; the rotation figures are either both NaN (no orientations) or
  /// both finite.
  [[nodiscard]] bool usable() const;
};

/// k-fold cross-validation of `fit` on `samples`: the samples are split by
/// `cv_fold_assignment(n, folds, seed)` or, with `block_mm` > 0, by
/// `cv_block_fold_assignment(p_measured, block_mm, folds, seed)`, each fold is predicted by a model fitted on the other
/// k-1 folds, and a final model fitted on all samples gives the training residuals, the
/// method, the parameters and the volume for the coverage. Fails on invalid samples (see
/// `check_samples`), folds outside [2, n], fewer occupied cubes than folds, a `block_mm`
/// that is negative or not finite, an empty `fit`, or when any fit fails (the error says
/// which fold). `fitted_on_all`, when given, is the caller's model already fitted on all
/// `samples` and is used for the training figures instead of fitting them once more.
/// `held_out_mm`, when given, receives each sample's held-out position error (mm, sample order).
[[nodiscard]] Result<FitReport> cross_validate(const FieldSamples& samples, int folds, std::uint64_t seed,
                                               const FieldFitter& fit, double block_mm = 0.0,
                                               const FieldModel* fitted_on_all = nullptr,
                                               std::vector<double>* held_out_mm = nullptr);

}  // namespace hybridtrack::field
