#include "hybridtrack/field/polynomial_model.hpp"

#include <fmt/format.h>

#include <Eigen/Cholesky>
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>

namespace hybridtrack::field {
namespace {

/// Relative CV tolerance of the degree selection: the smallest degree within it of the best wins.
constexpr double kDegreeSelectionTolerance = 0.005;
/// Smallest accepted reciprocal condition estimate of the regularised normal equations.
constexpr double kMinReciprocalCondition = 1e-14;
/// Rows of the design matrix built at a time.
constexpr Eigen::Index kRowBlock = 512;

using Chebyshev = std::array<double, kMaxPolynomialDegree + 1>;

/// T_0(x) .. T_degree(x) by the three-term recurrence T_{k+1} = 2 x T_k - T_{k-1}.
void chebyshev(double x, int degree, Chebyshev& t) {
  t[0] = 1.0;
  if (degree >= 1) t[1] = x;
  for (int k = 2; k <= degree; ++k) t[k] = 2.0 * x * t[k - 1] - t[k - 2];
}

/// Calls visit(i, T_a(x) T_b(y) T_c(z)) for the basis functions in their fixed order:
/// a ascending, then b, then c, with a + b + c <= degree.
template <class Visit>
void for_each_basis(const Eigen::Vector3d& u, int degree, Visit&& visit) {
  Chebyshev tx{};
  Chebyshev ty{};
  Chebyshev tz{};
  chebyshev(u.x(), degree, tx);
  chebyshev(u.y(), degree, ty);
  chebyshev(u.z(), degree, tz);
  Eigen::Index i = 0;
  for (int a = 0; a <= degree; ++a) {
    for (int b = 0; b <= degree - a; ++b) {
      const double tab = tx[a] * ty[b];
      for (int c = 0; c <= degree - a - b; ++c) visit(i++, tab * tz[c]);
    }
  }
}

Result<void> check_options(const PolynomialOptions& o) {
  if (o.degree < -1 || o.degree > kMaxPolynomialDegree) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("polynomial degree {} is outside -1 (choose by CV) .. {}", o.degree, kMaxPolynomialDegree));
  }
  if (o.degree == -1 && (o.max_degree < 1 || o.max_degree > kMaxPolynomialDegree)) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("polynomial max_degree {} is outside 1 .. {}", o.max_degree, kMaxPolynomialDegree));
  }
  if (!std::isfinite(o.lambda) || o.lambda < 0.0) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("polynomial ridge lambda {} is not a finite value >= 0", o.lambda));
  }
  if (!std::isfinite(o.cv_block_mm) || o.cv_block_mm < 0.0) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("polynomial CV block {} mm is not a finite value >= 0", o.cv_block_mm));
  }
  if (!std::isfinite(o.support_cell_mm) || o.support_cell_mm < 0.0) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("polynomial support cell {} mm is not a finite value >= 0", o.support_cell_mm));
  }
  if (o.degree == -1 && o.folds < 2) {
    return fail(ErrorCode::InvalidArgument, fmt::format("degree selection needs folds >= 2, got {}", o.folds));
  }
  return {};
}

}  // namespace

Result<std::unique_ptr<PolynomialModel>> PolynomialModel::fit(const FieldSamples& samples,
                                                              const PolynomialOptions& options) {
  if (Result<void> ok = check_options(options); !ok) return std::unexpected(ok.error());
  if (Result<void> ok = check_samples(samples); !ok) return std::unexpected(ok.error());
  const std::size_t n = samples.size();

  if (options.degree < 0) {
    // Degree selection: cross-validate every degree whose basis fits into the smallest training fold.
    const auto folds = static_cast<std::size_t>(options.folds);
    if (folds > n) {
      return fail(ErrorCode::InvalidArgument,
                  fmt::format("degree selection by {}-fold cross-validation needs at least {} samples, got {}", folds,
                              folds, n));
    }
    const std::size_t smallest_training = n - (n + folds - 1) / folds;
    int top = options.max_degree;
    while (top >= 1 && polynomial_basis_count(top) > smallest_training) --top;
    if (top < 1) {
      return fail(ErrorCode::InvalidArgument,
                  fmt::format("degree selection by {}-fold cross-validation needs {} samples per training fold for "
                              "degree 1 (4 basis functions), but {} samples leave only {}",
                              folds, polynomial_basis_count(1), n, smallest_training));
    }
    // Spatial blocks when the samples fill enough of them, single samples otherwise.
    double block_mm = options.cv_block_mm;
    if (block_mm > 0.0) {
      std::size_t blocks = 0;
      (void)cv_block_fold_assignment(samples.p_measured_em, block_mm, options.folds, options.seed, &blocks);
      if (blocks < 2 * static_cast<std::size_t>(options.folds)) block_mm = 0.0;
    }
    std::vector<double> cv_rms;
    for (int d = 1; d <= top; ++d) {
      PolynomialOptions fixed = options;
      fixed.degree = d;
      Result<FitReport> report = cross_validate(
          samples, options.folds, options.seed, [&](const FieldSamples& s) { return fit_polynomial(s, fixed); },
          block_mm);
      if (!report && block_mm > 0.0) break;  // a blocked training fold too small for degree d: stop here
      if (!report) return std::unexpected(report.error().with_context(fmt::format("degree selection, degree {}", d)));
      cv_rms.push_back(report->cv_rms_mm);
    }
    if (cv_rms.empty()) {
      return fail(ErrorCode::InvalidArgument,
                  fmt::format("degree selection: no degree could be cross-validated on {} samples in {} mm blocks", n,
                              block_mm));
    }
    const double best = *std::min_element(cv_rms.begin(), cv_rms.end());
    const int tried = static_cast<int>(cv_rms.size());
    int chosen = tried;
    for (int d = 1; d <= tried; ++d) {
      if (cv_rms[static_cast<std::size_t>(d - 1)] <= (1.0 + kDegreeSelectionTolerance) * best) {
        chosen = d;
        break;
      }
    }
    PolynomialOptions fixed = options;
    fixed.degree = chosen;
    Result<std::unique_ptr<PolynomialModel>> model = fit(samples, fixed);
    if (!model) return model;
    (*model)->degree_cv_rms_mm_ = std::move(cv_rms);
    (*model)->selection_folds_ = options.folds;
    return model;
  }

  const int degree = options.degree;
  const std::size_t m = polynomial_basis_count(degree);
  if (n < m) {
    return fail(
        ErrorCode::InvalidArgument,
        fmt::format("polynomial degree {} has {} basis functions but only {} samples were given", degree, m, n));
  }
  const Volume volume = supported_volume(samples.p_measured_em, options.support_cell_mm);
  const Eigen::Vector3d extent = volume.max_mm - volume.min_mm;
  for (int k = 0; k < 3; ++k) {
    if (!(extent(k) > 0.0)) {
      return fail(ErrorCode::Degenerate,
                  fmt::format("the measured positions span {} mm along axis {} (of x, y, z = 0, 1, 2); the polynomial "
                              "needs extent along every axis",
                              extent(k), k));
    }
  }

  std::unique_ptr<PolynomialModel> model(new PolynomialModel());
  model->degree_ = degree;
  model->lambda_ = options.lambda;
  model->corrects_orientation_ = samples.has_orientation();
  model->volume_ = volume;
  model->centre_mm_ = 0.5 * (volume.min_mm + volume.max_mm);
  model->inverse_half_extent_per_mm_ = (0.5 * extent).cwiseInverse();

  const Eigen::Index basis = static_cast<Eigen::Index>(m);
  const Eigen::Index outputs = model->corrects_orientation_ ? 6 : 3;
  Eigen::MatrixXd gram = Eigen::MatrixXd::Zero(basis, basis);  // lower triangle of A^T A
  Eigen::MatrixXd rhs = Eigen::MatrixXd::Zero(basis, outputs);
  Eigen::MatrixXd block(kRowBlock, basis);
  Eigen::MatrixXd targets(kRowBlock, outputs);
  const auto rows_total = static_cast<Eigen::Index>(n);
  for (Eigen::Index start = 0; start < rows_total; start += kRowBlock) {
    const Eigen::Index rows = std::min(kRowBlock, rows_total - start);
    for (Eigen::Index r = 0; r < rows; ++r) {
      const auto i = static_cast<std::size_t>(start + r);
      const Eigen::Vector3d& p = samples.p_measured_em[i];
      const Eigen::Vector3d u = (p - model->centre_mm_).cwiseProduct(model->inverse_half_extent_per_mm_);
      for_each_basis(u, degree, [&](Eigen::Index j, double value) { block(r, j) = value; });
      targets.block<1, 3>(r, 0) = (samples.p_reference_em[i] - p).transpose();
      if (outputs == 6) {
        targets.block<1, 3>(r, 3) =
            rotation_offset_rad(samples.q_reference_em[i], samples.q_measured_em[i]).transpose();
      }
    }
    gram.selfadjointView<Eigen::Lower>().rankUpdate(block.topRows(rows).transpose());
    rhs.noalias() += block.topRows(rows).transpose() * targets.topRows(rows);
  }
  const double ridge = options.lambda * gram.diagonal().mean();
  gram.diagonal().array() += ridge;
  const Eigen::LLT<Eigen::MatrixXd, Eigen::Lower> llt(gram);
  const double rcond = llt.info() == Eigen::Success ? llt.rcond() : 0.0;
  if (!(rcond >= kMinReciprocalCondition)) {
    return fail(
        ErrorCode::Degenerate,
        fmt::format("the normal equations of degree {} (lambda {:g}) are singular: reciprocal condition {:.3g}; "
                    "the {} samples do not determine {} basis functions (raise lambda or lower the degree)",
                    degree, options.lambda, rcond, n, m));
  }
  const Eigen::MatrixXd coefficients = llt.solve(rhs);
  model->position_coefficients_ = coefficients.leftCols<3>().transpose();
  if (outputs == 6) {
    model->rotation_coefficients_ = coefficients.rightCols<3>().transpose();
  } else {
    model->rotation_coefficients_ = Eigen::Matrix<double, 3, Eigen::Dynamic>::Zero(3, basis);
  }
  return model;
}

Result<std::unique_ptr<PolynomialModel>> PolynomialModel::from_parameters(
    int degree, double lambda, const Volume& volume, Eigen::Matrix<double, 3, Eigen::Dynamic> position_coefficients,
    Eigen::Matrix<double, 3, Eigen::Dynamic> rotation_coefficients) {
  if (degree < 0 || degree > kMaxPolynomialDegree) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("polynomial degree {} is outside 0 .. {}", degree, kMaxPolynomialDegree));
  }
  if (!std::isfinite(lambda) || lambda < 0.0) {
    return fail(ErrorCode::InvalidArgument, fmt::format("polynomial lambda {} is not a number >= 0", lambda));
  }
  const Eigen::Vector3d extent = volume.max_mm - volume.min_mm;
  if (!volume.min_mm.allFinite() || !volume.max_mm.allFinite() || !(extent.array() > 0.0).all()) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("polynomial volume [{}, {}, {}] .. [{}, {}, {}] mm has no extent along some axis",
                            volume.min_mm.x(), volume.min_mm.y(), volume.min_mm.z(), volume.max_mm.x(),
                            volume.max_mm.y(), volume.max_mm.z()));
  }
  const auto basis = static_cast<Eigen::Index>(polynomial_basis_count(degree));
  if (position_coefficients.cols() != basis) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("polynomial degree {} needs {} position coefficients per axis, got {}", degree, basis,
                            position_coefficients.cols()));
  }
  if (rotation_coefficients.cols() != 0 && rotation_coefficients.cols() != basis) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("polynomial degree {} needs 0 or {} rotation coefficients per axis, got {}", degree,
                            basis, rotation_coefficients.cols()));
  }
  if (!position_coefficients.allFinite() || !rotation_coefficients.allFinite()) {
    return fail(ErrorCode::InvalidArgument, "polynomial coefficients contain NaN or Inf");
  }
  std::unique_ptr<PolynomialModel> model(new PolynomialModel());
  model->degree_ = degree;
  model->lambda_ = lambda;
  model->corrects_orientation_ = rotation_coefficients.cols() != 0;
  model->volume_ = volume;
  model->centre_mm_ = 0.5 * (volume.min_mm + volume.max_mm);
  model->inverse_half_extent_per_mm_ = (0.5 * extent).cwiseInverse();
  model->position_coefficients_ = std::move(position_coefficients);
  model->rotation_coefficients_ = model->corrects_orientation_
                                      ? std::move(rotation_coefficients)
                                      : Eigen::Matrix<double, 3, Eigen::Dynamic>::Zero(3, basis);
  return model;
}

Eigen::Vector3d PolynomialModel::evaluate(const Eigen::Matrix<double, 3, Eigen::Dynamic>& coefficients,
                                          const Eigen::Vector3d& p_em) const {
  const Eigen::Vector3d u = (p_em - centre_mm_).cwiseProduct(inverse_half_extent_per_mm_);
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  for_each_basis(u, degree_, [&](Eigen::Index j, double value) { sum += value * coefficients.col(j); });
  return sum;
}

Eigen::Vector3d PolynomialModel::position_offset(const Eigen::Vector3d& p_em) const {
  return evaluate(position_coefficients_, p_em);
}

Eigen::Vector3d PolynomialModel::rotation_correction(const Eigen::Vector3d& p_em) const {
  if (!corrects_orientation_) return Eigen::Vector3d::Zero();
  return evaluate(rotation_coefficients_, p_em);
}

std::string PolynomialModel::parameters() const {
  const std::string how = selection_folds_ > 0 ? fmt::format(" (by {}-fold CV)", selection_folds_) : std::string();
  return fmt::format("degree {}{}, lambda {:g}, {} basis functions", degree_, how, lambda_, basis_size());
}

Result<std::unique_ptr<FieldModel>> fit_polynomial(const FieldSamples& samples, const PolynomialOptions& options) {
  Result<std::unique_ptr<PolynomialModel>> model = PolynomialModel::fit(samples, options);
  if (!model) return std::unexpected(model.error());
  return std::unique_ptr<FieldModel>(std::move(*model));
}

}  // namespace hybridtrack::field
