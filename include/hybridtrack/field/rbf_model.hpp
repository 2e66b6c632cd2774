#pragma once
/// A radial-basis-function static-distortion model ("rbf"): a polyharmonic spline with a
/// linear polynomial tail, fitted to scattered calibration samples with optional smoothing.
/// A smooth, local alternative to the paper's lookup table (paper 2.4, eqs. 2-3).

#include <Eigen/Core>
#include <cstddef>
#include <memory>
#include <string>
#include <string_view>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/field/cross_validation.hpp"
#include "hybridtrack/field/field_model.hpp"

namespace hybridtrack::field {

/// How `fit_rbf` fits.
struct RbfOptions {
  /// Smoothing (ridge) weight s >= 0: N * s is added to the kernel diagonal, so for N samples
  /// the fit minimises (1/N) sum |f(x_i) - y_i|^2 + s * (spline energy) and s means the same
  /// for any N. Kernel values are taken in normalised coordinates (see `RbfModel`), so s does
  /// not depend on the mm scale either. 0 interpolates the samples exactly.
  double smoothing = 1e-3;
  /// Largest number of centres. With more samples, max_centres of them are used, picked
  /// deterministically by an even stride through the sample order (index floor(k N / M));
  /// `RbfModel::centres()` and `parameters()` say so. The dense solve costs O(M^3) time and
  /// O(M^2) memory (3000 centres: 72 MB). >= 4.
  std::size_t max_centres = 3000;
  /// Cell size of the support mask of `volume()` (mm, see `supported_volume`); 0: the
  /// bounding box of the samples alone.
  double support_cell_mm = 25.0;
};

/// Polyharmonic spline f(u) = sum_j w_j phi(|u - c_j|) + a_0 + a^T u per output component
/// (Delta x, y, z in mm and, with orientations, the rotation vector r = log(q_ref q_meas^-1)
/// in rad), with the kernel phi(r) = r^3: the 3-D polyharmonic spline of order 2, C^2
/// smooth, conditionally positive definite of order 2, hence the linear tail (which it
/// reproduces exactly at any smoothing). Positions are normalised isotropically,
/// u = (p - box centre) / (half the largest box extent), so the kernel stays radial.
/// Fitted by one dense solve of the saddle-point system
///     [K + N s I  P] [w]   [y]
///     [P^T        0] [a] = [0],  K_ij = phi(|u_i - u_j|), P_i = [1 u_i^T],
/// with all output components as right-hand sides, by the null-space method: with the QR
/// factorisation P = [Q1 Z] [R; 0], w = Z b where (Z^T (K + N s I) Z) b = Z^T y is solved by
/// Cholesky (positive definite because r^3 is conditionally positive definite of order 2),
/// then a = R^-1 Q1^T (y - (K + N s I) w). Half the flops of an LU of the full system. Evaluation is O(M) per query,
/// allocation-free and thread-safe.
class RbfModel final : public FieldModel, public DescribesParameters {
 public:
  /// Fits to `samples` (see `check_samples`). Fails on invalid samples or options (the
  /// message names the value), fewer than 4 samples, coplanar samples (the linear tail is
  /// undetermined), or a singular system (e.g. repeated positions with smoothing 0).
  [[nodiscard]] static Result<std::unique_ptr<RbfModel>> fit(const FieldSamples& samples,
                                                             const RbfOptions& options = {});

  /// Rebuilds a fitted model from its stored parameters (model files): the smoothing and the
  /// number of samples the fit was given (both descriptive), the volume (its box defines the
  /// normalisation), the centres in normalised coordinates (3 x M, M >= 4), the position
  /// weights (mm, 3 x M) and tail [a_0 a] (mm, 3 x 4), and the rotation weights (rad, 3 x M,
  /// or 0 columns when orientation is not corrected) and tail. Fails, naming the value, on
  /// wrong shapes, a volume without extent, or NaN/Inf.
  [[nodiscard]] static Result<std::unique_ptr<RbfModel>> from_parameters(
      double smoothing, std::size_t samples_given, const Volume& volume,
      Eigen::Matrix<double, 3, Eigen::Dynamic> centres_normalised,
      Eigen::Matrix<double, 3, Eigen::Dynamic> position_weights, const Eigen::Matrix<double, 3, 4>& position_tail,
      Eigen::Matrix<double, 3, Eigen::Dynamic> rotation_weights, const Eigen::Matrix<double, 3, 4>& rotation_tail);

  /// "rbf".
  [[nodiscard]] std::string_view method() const override { return "rbf"; }
  /// Delta(p) (EM frame, mm) at a measured position `p_em` (mm).
  [[nodiscard]] Eigen::Vector3d position_offset(const Eigen::Vector3d& p_em) const override;
  /// True when the samples had orientations.
  [[nodiscard]] bool corrects_orientation() const override { return corrects_orientation_; }
  /// r(p) (rotation vector, EM frame, rad) at `p_em` (mm); zero without orientations.
  [[nodiscard]] Eigen::Vector3d rotation_correction(const Eigen::Vector3d& p_em) const override;
  /// Bounding box of all measured training positions (EM frame, mm).
  [[nodiscard]] const Volume& volume() const override { return volume_; }
  /// "kernel r^3 + linear, smoothing 0.001, 2000 centres" (", of 5000 samples" when subsampled).
  [[nodiscard]] std::string parameters() const override;

  /// Number of centres M (the samples used).
  [[nodiscard]] std::size_t centres() const { return static_cast<std::size_t>(centres_.cols()); }
  /// Number of samples given to the fit (>= centres()).
  [[nodiscard]] std::size_t samples_given() const { return samples_given_; }
  /// The smoothing weight s used.
  [[nodiscard]] double smoothing() const { return smoothing_; }
  /// Centres in normalised coordinates u = (p - box centre) / (half the largest box extent).
  [[nodiscard]] const Eigen::Matrix<double, 3, Eigen::Dynamic>& centres_normalised() const { return centres_; }
  /// Position weights (mm), one column per centre.
  [[nodiscard]] const Eigen::Matrix<double, 3, Eigen::Dynamic>& position_weights() const { return position_weights_; }
  /// Position tail [a_0 a] (mm).
  [[nodiscard]] const Eigen::Matrix<double, 3, 4>& position_tail() const { return position_tail_; }
  /// Rotation weights (rad), one column per centre; zeros without orientations.
  [[nodiscard]] const Eigen::Matrix<double, 3, Eigen::Dynamic>& rotation_weights() const { return rotation_weights_; }
  /// Rotation tail [a_0 a] (rad); zeros without orientations.
  [[nodiscard]] const Eigen::Matrix<double, 3, 4>& rotation_tail() const { return rotation_tail_; }

 private:
  RbfModel() = default;
  [[nodiscard]] Eigen::Vector3d evaluate(const Eigen::Matrix<double, 3, Eigen::Dynamic>& weights,
                                         const Eigen::Matrix<double, 3, 4>& tail, const Eigen::Vector3d& p_em) const;

  bool corrects_orientation_ = false;
  double smoothing_ = 0.0;
  std::size_t samples_given_ = 0;
  Volume volume_;
  Eigen::Vector3d centre_mm_ = Eigen::Vector3d::Zero();
  double inverse_scale_per_mm_ = 1.0;
  Eigen::Matrix<double, 3, Eigen::Dynamic> centres_;                                 ///< normalised coordinates
  Eigen::Matrix<double, 3, Eigen::Dynamic> position_weights_;                        ///< mm, one column per centre
  Eigen::Matrix<double, 3, Eigen::Dynamic> rotation_weights_;                        ///< rad, one column per centre
  Eigen::Matrix<double, 3, 4> position_tail_ = Eigen::Matrix<double, 3, 4>::Zero();  ///< [a_0 a] (mm)
  Eigen::Matrix<double, 3, 4> rotation_tail_ = Eigen::Matrix<double, 3, 4>::Zero();  ///< [a_0 a] (rad)
};

/// `RbfModel::fit` as a generic `FieldModel` (for `cross_validate` and the CLI).
[[nodiscard]] Result<std::unique_ptr<FieldModel>> fit_rbf(const FieldSamples& samples, const RbfOptions& options = {});

}  // namespace hybridtrack::field
