#pragma once
/// A global polynomial static-distortion model ("poly"): Delta(p) and the orientation
/// correction r(p) as tensor Chebyshev polynomials of bounded total degree, fitted by ridge-
/// regularised least squares to scattered calibration samples. A smooth replacement for the
/// paper's 5 x 5 x 5 lookup table with linear interpolation (paper 2.4, eqs. 2-3).

#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/field/cross_validation.hpp"
#include "hybridtrack/field/field_model.hpp"

namespace hybridtrack::field {

/// Highest total degree a `PolynomialModel` supports (286 basis functions); evaluation uses
/// fixed-size arrays of this length.
inline constexpr int kMaxPolynomialDegree = 10;

/// Number of basis functions T_a(x) T_b(y) T_c(z) with a + b + c <= degree:
/// (d + 1)(d + 2)(d + 3) / 6, e.g. 4, 10, 20, 35, 56, 84 for degrees 1..6.
[[nodiscard]] constexpr std::size_t polynomial_basis_count(int degree) {
  const auto d = static_cast<std::size_t>(degree);
  return (d + 1) * (d + 2) * (d + 3) / 6;
}

/// How `fit_polynomial` fits.
struct PolynomialOptions {
  /// Total degree 0..kMaxPolynomialDegree, or -1: choose among 1..max_degree by k-fold
  /// cross-validation of the held-out position error: the smallest degree whose CV RMS is
  /// within 0.5 % of the best one (degrees with more basis functions than a training fold has
  /// samples are skipped).
  int degree = -1;
  int max_degree = 6;  ///< highest degree tried when degree == -1 (1..kMaxPolynomialDegree)
  /// Ridge weight, relative: lambda * mean(diag(A^T A)) is added to the diagonal of the
  /// normal equations (A = design matrix), so it does not depend on the sample count. >= 0.
  double lambda = 1e-6;
  int folds = 5;           ///< k of the degree-selection cross-validation (>= 2)
  /// Spatial blocks of the degree-selection cross-validation (mm, see
  /// `cv_block_fold_assignment`); 0: folds of single samples. Blocks keep a dense sweep
  /// from hiding a degree that oscillates between its passes.
  double cv_block_mm = 50.0;
  std::uint64_t seed = 1;  ///< seed of the degree-selection fold shuffle
  /// Cell size of the support mask of `volume()` (mm, see `supported_volume`); 0: the
  /// bounding box of the samples alone.
  double support_cell_mm = 25.0;
};

/// Tensor-Chebyshev distortion model. Positions are mapped into [-1, 1]^3 by the bounding
/// box of the measured training positions (which is `volume()`); outside it the polynomial
/// extrapolates (callers check `volume()`). Each output component (Delta x, y, z in mm and,
/// with orientations, the rotation vector r = log(q_ref * q_meas^-1) in rad) has its own
/// coefficients. Immutable; evaluation is allocation-free and thread-safe.
///
/// Solver: the normal equations (A^T A + mu I) c = A^T y, accumulated in blocks of rows and
/// solved by Cholesky (LLT). The Chebyshev basis on [-1, 1] keeps A^T A well conditioned
/// (far from the monomial Hilbert-like case), the ridge keeps it positive definite, and the
/// cost is O(N m^2) time and O(m^2) memory for N samples and m <= 286 basis functions; QR of
/// the N x m design matrix would need O(N m) memory (229 MB for 100,000 samples at degree 10)
/// for accuracy not needed here. A reciprocal condition estimate below 1e-14 is an error.
class PolynomialModel final : public FieldModel, public DescribesParameters {
 public:
  /// Fits to `samples` (see `check_samples`). Fails on invalid samples or options (the
  /// message names the value), fewer samples than basis functions (both numbers named),
  /// samples without extent along an axis, or singular normal equations.
  [[nodiscard]] static Result<std::unique_ptr<PolynomialModel>> fit(const FieldSamples& samples,
                                                                    const PolynomialOptions& options = {});

  /// Rebuilds a fitted model from its stored parameters (model files): total degree, ridge
  /// weight, the volume (its box defines the [-1, 1]^3 mapping), the position coefficients
  /// (mm, 3 x polynomial_basis_count(degree)) and the rotation coefficients (rad, same shape,
  /// or 0 columns when orientation is not corrected). Basis order as `fit` uses it: the
  /// column of T_a(x) T_b(y) T_c(z) comes in the nested loops a = 0..d, b = 0..d-a,
  /// c = 0..d-a-b (c fastest). Fails, naming the
  /// value, on a degree out of range, a volume without extent, wrong shapes or NaN/Inf.
  [[nodiscard]] static Result<std::unique_ptr<PolynomialModel>> from_parameters(
      int degree, double lambda, const Volume& volume, Eigen::Matrix<double, 3, Eigen::Dynamic> position_coefficients,
      Eigen::Matrix<double, 3, Eigen::Dynamic> rotation_coefficients);

  /// "poly".
  [[nodiscard]] std::string_view method() const override { return "poly"; }
  /// Delta(p) (EM frame, mm) at a measured position `p_em` (mm).
  [[nodiscard]] Eigen::Vector3d position_offset(const Eigen::Vector3d& p_em) const override;
  /// True when the samples had orientations.
  [[nodiscard]] bool corrects_orientation() const override { return corrects_orientation_; }
  /// r(p) (rotation vector, EM frame, rad) at `p_em` (mm); zero without orientations.
  [[nodiscard]] Eigen::Vector3d rotation_correction(const Eigen::Vector3d& p_em) const override;
  /// Bounding box of the measured training positions (EM frame, mm).
  [[nodiscard]] const Volume& volume() const override { return volume_; }
  /// "degree 4 (by 5-fold CV), lambda 1e-06, 35 basis functions".
  [[nodiscard]] std::string parameters() const override;

  /// The total degree used (chosen by cross-validation when the options said -1).
  [[nodiscard]] int degree() const { return degree_; }
  /// The relative ridge weight used.
  [[nodiscard]] double lambda() const { return lambda_; }
  /// Number of basis functions per output component.
  [[nodiscard]] std::size_t basis_size() const { return polynomial_basis_count(degree_); }
  /// Position coefficients (mm), one column per basis function.
  [[nodiscard]] const Eigen::Matrix<double, 3, Eigen::Dynamic>& position_coefficients() const {
    return position_coefficients_;
  }
  /// Rotation coefficients (rad), one column per basis function; zeros without orientations.
  [[nodiscard]] const Eigen::Matrix<double, 3, Eigen::Dynamic>& rotation_coefficients() const {
    return rotation_coefficients_;
  }
  /// CV RMS position error (mm) of degree 1, 2, ... as tried by the degree selection; empty
  /// when the degree was given.
  [[nodiscard]] const std::vector<double>& degree_cv_rms_mm() const { return degree_cv_rms_mm_; }

 private:
  PolynomialModel() = default;
  [[nodiscard]] Eigen::Vector3d evaluate(const Eigen::Matrix<double, 3, Eigen::Dynamic>& coefficients,
                                         const Eigen::Vector3d& p_em) const;

  int degree_ = 0;
  double lambda_ = 0.0;
  int selection_folds_ = 0;
  bool corrects_orientation_ = false;
  Volume volume_;
  Eigen::Vector3d centre_mm_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d inverse_half_extent_per_mm_ = Eigen::Vector3d::Ones();
  Eigen::Matrix<double, 3, Eigen::Dynamic> position_coefficients_;  ///< mm, one column per basis function
  Eigen::Matrix<double, 3, Eigen::Dynamic> rotation_coefficients_;  ///< rad, one column per basis function
  std::vector<double> degree_cv_rms_mm_;
};

/// `PolynomialModel::fit` as a generic `FieldModel` (for `cross_validate` and the CLI).
[[nodiscard]] Result<std::unique_ptr<FieldModel>> fit_polynomial(const FieldSamples& samples,
                                                                 const PolynomialOptions& options = {});

}  // namespace hybridtrack::field
