#include "hybridtrack/field/rbf_model.hpp"

#include <fmt/format.h>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/Householder>
#include <algorithm>
#include <cmath>
#include <vector>

namespace hybridtrack::field {
namespace {

/// Smallest accepted reciprocal condition estimate of the projected kernel system.
constexpr double kMinRbfReciprocalCondition = 1e-15;
/// Smallest accepted spread normal to the best-fit plane, relative to the normalised scale.
constexpr double kMinRelativeThickness = 1e-6;

/// The polyharmonic kernel phi(r) = r^3.
double kernel(double r) {
  return r * r * r;
}

/// Householder QR of the N x 4 tail basis P = Q [R; 0], Q = H_0 H_1 H_2 H_3 with
/// H_k = I - tau_k v_k v_k^T acting on rows k.., v_k = [1; essential_k]. `matrix` holds R on
/// and above the diagonal and the essential parts below it (LAPACK layout). Unblocked, by
/// hand: Eigen's blocked HouseholderQR trips a false -Wmaybe-uninitialized in GCC 12.
struct TailQr {
  Eigen::MatrixXd matrix;
  Eigen::Vector4d tau = Eigen::Vector4d::Zero();
};

TailQr factor_tail(const Eigen::MatrixXd& p) {
  TailQr qr{p};
  const Eigen::Index rows = p.rows();
  Eigen::Vector4d workspace;
  for (Eigen::Index k = 0; k < 4; ++k) {
    double beta = 0.0;
    qr.matrix.col(k).tail(rows - k).makeHouseholderInPlace(qr.tau(k), beta);
    qr.matrix(k, k) = beta;
    if (k < 3) {
      qr.matrix.bottomRightCorner(rows - k, 3 - k)
          .applyHouseholderOnTheLeft(qr.matrix.col(k).tail(rows - k - 1), qr.tau(k), workspace.data());
    }
  }
  return qr;
}

/// a <- H_k a (rows k.. of a change).
void reflect(const TailQr& qr, Eigen::Index k, Eigen::MatrixXd& a) {
  const Eigen::Index rows = qr.matrix.rows();
  Eigen::VectorXd v(rows - k);
  v(0) = 1.0;
  v.tail(rows - k - 1) = qr.matrix.col(k).tail(rows - k - 1);
  const Eigen::RowVectorXd vt_a = v.transpose() * a.bottomRows(rows - k);
  a.bottomRows(rows - k).noalias() -= (qr.tau(k) * v) * vt_a;
}

/// a <- Q^T a = H_3 H_2 H_1 H_0 a: O(rows x cols).
void apply_q_transpose(const TailQr& qr, Eigen::MatrixXd& a) {
  for (Eigen::Index k = 0; k < 4; ++k) reflect(qr, k, a);
}

/// a <- Q a = H_0 H_1 H_2 H_3 a.
void apply_q(const TailQr& qr, Eigen::MatrixXd& a) {
  for (Eigen::Index k = 3; k >= 0; --k) reflect(qr, k, a);
}

}  // namespace

Result<std::unique_ptr<RbfModel>> RbfModel::fit(const FieldSamples& samples, const RbfOptions& options) {
  if (!std::isfinite(options.smoothing) || options.smoothing < 0.0) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("rbf smoothing {} is not a finite value >= 0", options.smoothing));
  }
  if (!std::isfinite(options.support_cell_mm) || options.support_cell_mm < 0.0) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("rbf support cell {} mm is not a finite value >= 0", options.support_cell_mm));
  }
  if (options.max_centres < 4) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("rbf max_centres {} is below 4 (the linear tail needs 4 points)", options.max_centres));
  }
  if (Result<void> ok = check_samples(samples); !ok) return std::unexpected(ok.error());
  const std::size_t n = samples.size();
  if (n < 4) {
    return fail(ErrorCode::InvalidArgument, fmt::format("rbf with a linear tail needs at least 4 samples, got {}", n));
  }

  // Deterministic subsample: an even stride through the sample order.
  const std::size_t m = std::min(n, options.max_centres);
  std::vector<std::size_t> used(m);
  for (std::size_t k = 0; k < m; ++k) used[k] = k * n / m;  // k < m <= n: no overflow for any n that fits in memory

  std::unique_ptr<RbfModel> model(new RbfModel());
  model->corrects_orientation_ = samples.has_orientation();
  model->smoothing_ = options.smoothing;
  model->samples_given_ = n;
  model->volume_ = supported_volume(samples.p_measured_em, options.support_cell_mm);
  const Eigen::Vector3d extent = model->volume_.max_mm - model->volume_.min_mm;
  const double half_scale = 0.5 * extent.maxCoeff();
  if (!(half_scale > 0.0)) {
    return fail(ErrorCode::Degenerate, fmt::format("all {} measured positions coincide", n));
  }
  model->centre_mm_ = 0.5 * (model->volume_.min_mm + model->volume_.max_mm);
  model->inverse_scale_per_mm_ = 1.0 / half_scale;

  const auto mi = static_cast<Eigen::Index>(m);
  model->centres_.resize(3, mi);
  for (Eigen::Index j = 0; j < mi; ++j) {
    model->centres_.col(j) =
        (samples.p_measured_em[used[static_cast<std::size_t>(j)]] - model->centre_mm_) * model->inverse_scale_per_mm_;
  }

  // Unisolvency of the linear tail: the centres must not be coplanar.
  const Eigen::Vector3d mean = model->centres_.rowwise().mean();
  const Eigen::Matrix3Xd centred = model->centres_.colwise() - mean;
  const Eigen::Matrix3d scatter = centred * centred.transpose() / static_cast<double>(m);
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(scatter);
  const double thickness = std::sqrt(std::max(eig.eigenvalues()(0), 0.0));
  if (!(thickness > kMinRelativeThickness)) {
    return fail(
        ErrorCode::Degenerate,
        fmt::format("the {} rbf centres are coplanar (RMS spread {:.3g} mm normal to their best-fit plane); the "
                    "linear tail needs 4 non-coplanar points",
                    m, thickness * half_scale));
  }

  // Kernel matrix with the smoothing on its diagonal, and the tail basis P = [1 u^T].
  Eigen::MatrixXd system(mi, mi);
  Eigen::MatrixXd tail_basis(mi, 4);
  const double diagonal = static_cast<double>(m) * options.smoothing;
  for (Eigen::Index j = 0; j < mi; ++j) {
    for (Eigen::Index i = j + 1; i < mi; ++i) {
      const double v = kernel((model->centres_.col(i) - model->centres_.col(j)).norm());
      system(i, j) = v;
      system(j, i) = v;
    }
    system(j, j) = diagonal;
    tail_basis(j, 0) = 1.0;
    tail_basis.block<1, 3>(j, 1) = model->centres_.col(j).transpose();
  }
  const Eigen::Index outputs = model->corrects_orientation_ ? 6 : 3;
  Eigen::MatrixXd rhs(mi, outputs);
  for (Eigen::Index j = 0; j < mi; ++j) {
    const std::size_t i = used[static_cast<std::size_t>(j)];
    rhs.block<1, 3>(j, 0) = (samples.p_reference_em[i] - samples.p_measured_em[i]).transpose();
    if (outputs == 6) {
      rhs.block<1, 3>(j, 3) = rotation_offset_rad(samples.q_reference_em[i], samples.q_measured_em[i]).transpose();
    }
  }

  // Null-space solve of the saddle-point system: with P = Q [R; 0] and Q = [Q1 Z], the
  // weights w = Z b satisfy P^T w = 0, and (Z^T A Z) b = Z^T y with A = K + N s I. Z^T A Z
  // is positive definite for distinct centres (r^3 is conditionally positive definite of
  // order 2), so Cholesky applies; the tail is a = R^-1 Q1^T (y - A w).
  const TailQr qr = factor_tail(tail_basis);
  apply_q_transpose(qr, system);
  system.transposeInPlace();
  apply_q_transpose(qr, system);  // Q^T A Q (A symmetric)
  apply_q_transpose(qr, rhs);     // Q^T y
  const Eigen::Index free = mi - 4;
  Eigen::MatrixXd b = Eigen::MatrixXd::Zero(free, outputs);
  if (free > 0) {
    const Eigen::LLT<Eigen::MatrixXd, Eigen::Lower> llt(system.bottomRightCorner(free, free));
    const double rcond = llt.info() == Eigen::Success ? llt.rcond() : 0.0;
    if (!(rcond >= kMinRbfReciprocalCondition)) {
      return fail(ErrorCode::Degenerate,
                  fmt::format("the rbf system of {} centres (smoothing {:g}) is singular: reciprocal condition {:.3g}; "
                              "repeated positions need smoothing > 0",
                              m, options.smoothing, rcond));
    }
    b = llt.solve(rhs.bottomRows(free));
  }
  const Eigen::MatrixXd tail_rhs = rhs.topRows(4) - system.topRightCorner(4, free) * b;
  const Eigen::MatrixXd tail = qr.matrix.topLeftCorner(4, 4).triangularView<Eigen::Upper>().solve(tail_rhs);
  Eigen::MatrixXd weights = Eigen::MatrixXd::Zero(mi, outputs);
  weights.bottomRows(free) = b;
  apply_q(qr, weights);
  if (!weights.allFinite() || !tail.allFinite()) {
    return fail(ErrorCode::Degenerate, fmt::format("the rbf solve of {} centres produced non-finite weights", m));
  }
  model->position_weights_ = weights.leftCols(3).transpose();
  model->position_tail_ = tail.leftCols(3).transpose();
  if (outputs == 6) {
    model->rotation_weights_ = weights.rightCols(3).transpose();
    model->rotation_tail_ = tail.rightCols(3).transpose();
  } else {
    model->rotation_weights_ = Eigen::Matrix<double, 3, Eigen::Dynamic>::Zero(3, mi);
  }
  return model;
}

Result<std::unique_ptr<RbfModel>> RbfModel::from_parameters(
    double smoothing, std::size_t samples_given, const Volume& volume,
    Eigen::Matrix<double, 3, Eigen::Dynamic> centres_normalised, Eigen::Matrix<double, 3, Eigen::Dynamic> position_weights,
    const Eigen::Matrix<double, 3, 4>& position_tail, Eigen::Matrix<double, 3, Eigen::Dynamic> rotation_weights,
    const Eigen::Matrix<double, 3, 4>& rotation_tail) {
  if (!std::isfinite(smoothing) || smoothing < 0.0) {
    return fail(ErrorCode::InvalidArgument, fmt::format("rbf smoothing {} is not a number >= 0", smoothing));
  }
  const Eigen::Index m = centres_normalised.cols();
  if (m < 4) return fail(ErrorCode::InvalidArgument, fmt::format("rbf has {} centres (needs at least 4)", m));
  if (samples_given < static_cast<std::size_t>(m)) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("rbf has {} centres but was given only {} samples", m, samples_given));
  }
  if (position_weights.cols() != m || (rotation_weights.cols() != 0 && rotation_weights.cols() != m)) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("rbf with {} centres has {} position and {} rotation weights (need {}, and {} or 0)", m,
                            position_weights.cols(), rotation_weights.cols(), m, m));
  }
  if (!centres_normalised.allFinite() || !position_weights.allFinite() || !rotation_weights.allFinite() ||
      !position_tail.allFinite() || !rotation_tail.allFinite()) {
    return fail(ErrorCode::InvalidArgument, "rbf centres, weights or tails contain NaN or Inf");
  }
  const Eigen::Vector3d extent = volume.max_mm - volume.min_mm;
  const double half_scale = 0.5 * extent.maxCoeff();
  if (!volume.min_mm.allFinite() || !volume.max_mm.allFinite() || !(half_scale > 0.0) || extent.minCoeff() < 0.0) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("rbf volume [{}, {}, {}] .. [{}, {}, {}] mm is empty or inverted", volume.min_mm.x(),
                            volume.min_mm.y(), volume.min_mm.z(), volume.max_mm.x(), volume.max_mm.y(),
                            volume.max_mm.z()));
  }
  std::unique_ptr<RbfModel> model(new RbfModel());
  model->corrects_orientation_ = rotation_weights.cols() != 0;
  model->smoothing_ = smoothing;
  model->samples_given_ = samples_given;
  model->volume_ = volume;
  model->centre_mm_ = 0.5 * (volume.min_mm + volume.max_mm);
  model->inverse_scale_per_mm_ = 1.0 / half_scale;
  model->centres_ = std::move(centres_normalised);
  model->position_weights_ = std::move(position_weights);
  model->position_tail_ = position_tail;
  if (model->corrects_orientation_) {
    model->rotation_weights_ = std::move(rotation_weights);
    model->rotation_tail_ = rotation_tail;
  } else {
    model->rotation_weights_ = Eigen::Matrix<double, 3, Eigen::Dynamic>::Zero(3, m);
  }
  return model;
}

Eigen::Vector3d RbfModel::evaluate(const Eigen::Matrix<double, 3, Eigen::Dynamic>& weights,
                                   const Eigen::Matrix<double, 3, 4>& tail, const Eigen::Vector3d& p_em) const {
  const Eigen::Vector3d u = (p_em - centre_mm_) * inverse_scale_per_mm_;
  Eigen::Vector3d sum = tail.col(0) + tail.rightCols<3>() * u;
  for (Eigen::Index j = 0; j < centres_.cols(); ++j) {
    sum += kernel((u - centres_.col(j)).norm()) * weights.col(j);
  }
  return sum;
}

Eigen::Vector3d RbfModel::position_offset(const Eigen::Vector3d& p_em) const {
  return evaluate(position_weights_, position_tail_, p_em);
}

Eigen::Vector3d RbfModel::rotation_correction(const Eigen::Vector3d& p_em) const {
  if (!corrects_orientation_) return Eigen::Vector3d::Zero();
  return evaluate(rotation_weights_, rotation_tail_, p_em);
}

std::string RbfModel::parameters() const {
  const std::string subset =
      centres() < samples_given_ ? fmt::format(" of {} samples (even stride)", samples_given_) : std::string();
  return fmt::format("kernel r^3 + linear tail, smoothing {:g}, {} centres{}", smoothing_, centres(), subset);
}

Result<std::unique_ptr<FieldModel>> fit_rbf(const FieldSamples& samples, const RbfOptions& options) {
  Result<std::unique_ptr<RbfModel>> model = RbfModel::fit(samples, options);
  if (!model) return std::unexpected(model.error());
  return std::unique_ptr<FieldModel>(std::move(*model));
}

}  // namespace hybridtrack::field
