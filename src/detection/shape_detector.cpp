#include "hybridtrack/detection/shape_detector.hpp"

#include <fmt/format.h>

#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <Eigen/SVD>
#include <cmath>
#include <exception>
#include <optional>
#include <utility>

#include "hybridtrack/detection/quantiles.hpp"

namespace hybridtrack::detection {
namespace {

/// The 4-D cross product of a, b, c: the vector orthogonal to all three whose entries are
/// the signed 3x3 minors of the 3x4 matrix [a; b; c] (zero when they are dependent).
Eigen::Vector4d cross4(const Eigen::Vector4d& a, const Eigen::Vector4d& b, const Eigen::Vector4d& c) {
  const double m01 = b(0) * c(1) - b(1) * c(0), m02 = b(0) * c(2) - b(2) * c(0), m03 = b(0) * c(3) - b(3) * c(0);
  const double m12 = b(1) * c(2) - b(2) * c(1), m13 = b(1) * c(3) - b(3) * c(1), m23 = b(2) * c(3) - b(3) * c(2);
  return Eigen::Vector4d(a(1) * m23 - a(2) * m13 + a(3) * m12, -(a(0) * m23 - a(2) * m03 + a(3) * m02),
                         a(0) * m13 - a(1) * m03 + a(3) * m01, -(a(0) * m12 - a(1) * m02 + a(2) * m01));
}

/// The proper rotation minimising sum_i w_i |b_i - R a_i|^2, given the weighted
/// cross-covariance H = sum_i w_i a_i b_i^T of centred points and an upper bound `e0` of the
/// answer's sum_i w_i b_i . R a_i (e.g. (sum w |a|^2 + sum w |b|^2) / 2). Horn's unit
/// quaternion is the eigenvector of the largest eigenvalue of the symmetric traceless 4x4
/// matrix N(H) (Horn 1987); that eigenvalue is found as the largest root of N's
/// characteristic polynomial P(x) = x^4 + c2 x^2 + c1 x + c0 (c2 = -2 |H|_F^2,
/// c1 = -8 det H, c0 = det N) by Newton's method from `e0`, which approaches it from above
/// without overshooting (P is convex beyond its largest root), and the eigenvector is the
/// largest column of the adjugate of N - x I (the QCP method, Theobald 2005). The same
/// answer as Kabsch/Umeyama with the reflection correction, also for three sensors
/// (rank-2 H), without an iterative SVD. Needs a non-collinear layout (a simple largest
/// eigenvalue).
Eigen::Quaterniond best_rotation(const Eigen::Matrix3d& H, double e0) {
  const double sxx = H(0, 0), sxy = H(0, 1), sxz = H(0, 2);
  const double syx = H(1, 0), syy = H(1, 1), syz = H(1, 2);
  const double szx = H(2, 0), szy = H(2, 1), szz = H(2, 2);
  Eigen::Matrix4d N;
  N << sxx + syy + szz, syz - szy, szx - sxz, sxy - syx,  //
      syz - szy, sxx - syy - szz, sxy + syx, szx + sxz,   //
      szx - sxz, sxy + syx, -sxx + syy - szz, syz + szy,  //
      sxy - syx, szx + sxz, syz + szy, -sxx - syy + szz;
  const double c2 = -2.0 * H.squaredNorm();
  const double c1 = -8.0 * H.determinant();
  const double c0 = N.determinant();
  double x = e0;
  for (int k = 0; k < 50; ++k) {
    const double x2 = x * x;
    const double p = (x2 + c2) * x2 + c1 * x + c0;
    const double dp = (4.0 * x2 + 2.0 * c2) * x + c1;
    if (!(dp > 0.0)) break;  // at a multiple root (not for a valid layout)
    const double step = p / dp;
    x -= step;
    if (std::abs(step) <= 1e-13 * std::abs(x)) break;
  }
  // The null vector of M = N - x I: the largest column of adj(M). Column j is the 4-D cross
  // product of the other three rows (orthogonal to them, so to every row when M has rank 3).
  const Eigen::Matrix4d M = N - x * Eigen::Matrix4d::Identity();
  Eigen::Vector4d best = Eigen::Vector4d::Zero();
  for (int j = 0; j < 4; ++j) {
    const Eigen::Vector4d v = cross4(M.row((j + 1) % 4), M.row((j + 2) % 4), M.row((j + 3) % 4));
    if (v.squaredNorm() > best.squaredNorm()) best = v;
  }
  return Eigen::Quaterniond(best(0), best(1), best(2), best(3)).normalized();
}

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

/// Layouts whose second singular value (after centring) is below this fraction of the
/// first are collinear, as in `registration::RegistrationOptions::min_relative_spread`.
constexpr double kMinRelativeSpread = 1e-6;

/// Per-test share of the false-alarm rate among m independent tests (Sidak).
double sidak_share(double alpha, std::size_t m) {
  return -std::expm1(std::log1p(-alpha) / static_cast<double>(m));
}

/// sqrt of the eigenvalues of a 3x3 scatter matrix, largest first (mm).
Eigen::Vector3d spread_singular_values(const Eigen::Matrix3d& scatter) {
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(scatter, Eigen::EigenvaluesOnly);
  const Eigen::Vector3d ev = eig.eigenvalues().cwiseMax(0.0);  // ascending
  return Eigen::Vector3d(std::sqrt(ev(2)), std::sqrt(ev(1)), std::sqrt(ev(0)));
}

}  // namespace

ShapeDetector::ShapeDetector(const RigidBody& body, const ShapeOptions& options, std::vector<double> q_pos,
                             std::vector<double> q_ori)
    : count_(body.sensors.size()),
      p_body_mm_(body.p_sensor_in_body_mm),
      options_(options),
      q_pos_(std::move(q_pos)),
      q_ori_(std::move(q_ori)),
      sigma2_mm2_(count_, kNaN),
      residuals_mm_(count_, kNaN),
      angles_deg_(count_, kNaN),
      angle_thresholds_deg_(count_, kNaN) {
  if (options.use_orientation) {
    q_body_sensor_.reserve(body.q_body_sensor.size());
    for (const Eigen::Quaterniond& q : body.q_body_sensor) q_body_sensor_.push_back(q.normalized());
  }
}

Result<std::unique_ptr<ShapeDetector>> ShapeDetector::create(const RigidBody& body, const ShapeOptions& options) {
  const std::size_t n = body.sensors.size();
  if (n < 3) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("body '{}' has {} sensors; the shape check needs at least 3", body.name, n));
  }
  if (body.p_sensor_in_body_mm.size() != n) {
    return fail(ErrorCode::InvalidArgument, fmt::format("body '{}' has {} sensor positions for {} sensors", body.name,
                                                        body.p_sensor_in_body_mm.size(), n));
  }
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  for (std::size_t i = 0; i < n; ++i) {
    if (!body.p_sensor_in_body_mm[i].allFinite()) {
      return fail(ErrorCode::InvalidArgument,
                  fmt::format("body '{}': position of sensor {} has a NaN or Inf coordinate", body.name, i));
    }
    centroid += body.p_sensor_in_body_mm[i];
  }
  centroid /= static_cast<double>(n);
  Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero();
  for (const Eigen::Vector3d& p : body.p_sensor_in_body_mm)
    scatter.noalias() += (p - centroid) * (p - centroid).transpose();
  const Eigen::Vector3d sv = spread_singular_values(scatter);
  if (!(sv(0) > 0.0) || sv(1) < kMinRelativeSpread * sv(0)) {
    return fail(ErrorCode::Degenerate,
                fmt::format("body '{}': sensor layout is collinear: singular values {:.4g}, {:.4g}, {:.4g} mm",
                            body.name, sv(0), sv(1), sv(2)));
  }
  if (!body.q_body_sensor.empty()) {
    if (body.q_body_sensor.size() != n) {
      return fail(ErrorCode::InvalidArgument, fmt::format("body '{}' has {} sensor orientations for {} sensors",
                                                          body.name, body.q_body_sensor.size(), n));
    }
    for (std::size_t i = 0; i < n; ++i) {
      const Eigen::Quaterniond& q = body.q_body_sensor[i];
      if (!q.coeffs().allFinite() || std::abs(q.norm() - 1.0) > kTextRotationTolerance) {
        return fail(ErrorCode::InvalidArgument,
                    fmt::format("body '{}': orientation of sensor {} (w={}, x={}, y={}, z={}) is not a unit quaternion",
                                body.name, i, q.w(), q.x(), q.y(), q.z()));
      }
    }
  }
  if (auto r = validate(options.threshold); !r) return std::unexpected(r.error());
  if (!std::isfinite(options.orientation_fixed_deg) || options.orientation_fixed_deg <= 0.0) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("orientation_fixed_deg {} is not finite and > 0", options.orientation_fixed_deg));
  }
  if (auto r = validate(options.noise); !r) return std::unexpected(r.error());

  std::vector<double> q_pos;
  std::vector<double> q_ori;
  if (!(options.threshold.fixed > 0.0)) {
    const double alpha = options.threshold.false_alarm_rate;
    const std::size_t max_tests = n + 1;  // the position part and one per sensor
    q_pos.assign((n + 1) * (n + 2), kNaN);
    q_ori.assign(n + 2, kNaN);
    try {
      for (std::size_t m = 1; m <= max_tests; ++m) {
        const double share = sidak_share(alpha, m);
        q_ori[m] = chi_square_upper_quantile(3.0, share);
        for (std::size_t valid = 3; valid <= n; ++valid) {
          q_pos[valid * (n + 2) + m] = chi_square_upper_quantile(3.0 * static_cast<double>(valid) - 6.0, share);
        }
      }
    } catch (const std::exception& ex) {
      return fail(ErrorCode::InvalidArgument,
                  fmt::format("chi-square quantile for false_alarm_rate {}: {}", alpha, ex.what()));
    }
  }
  return std::unique_ptr<ShapeDetector>(new ShapeDetector(body, options, std::move(q_pos), std::move(q_ori)));
}

void ShapeDetector::clear_last() {
  for (std::size_t i = 0; i < count_; ++i) {
    sigma2_mm2_[i] = kNaN;
    residuals_mm_[i] = kNaN;
    angles_deg_[i] = kNaN;
    angle_thresholds_deg_[i] = kNaN;
  }
  last_alarm_ = ShapeAlarm::None;
  last_orientation_deg_ = kNaN;
  last_chi2_ = kNaN;
}

Decision ShapeDetector::evaluate(const BodySnapshot& snapshot) {
  clear_last();
  Decision out;
  if (snapshot.sensors.size() != count_) return out;

  // Valid sensors and their weights w_i = 1 / sigma_i^2.
  std::size_t n = 0;
  double weight_sum = 0.0;
  double sigma2_sum = 0.0;
  Eigen::Vector3d c_body = Eigen::Vector3d::Zero();
  Eigen::Vector3d c_frame = Eigen::Vector3d::Zero();
  for (std::size_t i = 0; i < count_; ++i) {
    const SensorReading& s = snapshot.sensors[i];
    if (!s.has_position()) continue;
    const double sigma = options_.noise.sigma_mm(s.range_mm);
    sigma2_mm2_[i] = sigma * sigma;
    const double w = 1.0 / sigma2_mm2_[i];
    ++n;
    weight_sum += w;
    sigma2_sum += sigma2_mm2_[i];
    c_body += w * p_body_mm_[i];
    c_frame += w * s.p_mm;
  }
  if (n < 3) return out;
  c_body /= weight_sum;
  c_frame /= weight_sum;

  // Weighted Kabsch/Umeyama: H = sum w (p - c_p)(x - c_x)^T = U S V^T, R = V diag(1, 1, det) U^T.
  Eigen::Matrix3d scatter_body = Eigen::Matrix3d::Zero();
  Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
  double frame_spread = 0.0;  // sum_i w_i |b_i|^2
  for (std::size_t i = 0; i < count_; ++i) {
    if (std::isnan(sigma2_mm2_[i])) continue;
    const double w = 1.0 / sigma2_mm2_[i];
    const Eigen::Vector3d a = p_body_mm_[i] - c_body;
    const Eigen::Vector3d b = snapshot.sensors[i].p_mm - c_frame;
    scatter_body.noalias() += w * a * a.transpose();
    H.noalias() += w * a * b.transpose();
    frame_spread += w * b.squaredNorm();
  }
  // With every sensor valid the layout is the body's, checked in `create` (positive weights
  // do not change the rank); a subset may be collinear.
  if (n < count_) {
    const Eigen::Vector3d sv = spread_singular_values(scatter_body);
    if (!(sv(0) > 0.0) || sv(1) < kMinRelativeSpread * sv(0)) {
      for (std::size_t i = 0; i < count_; ++i) sigma2_mm2_[i] = kNaN;
      return out;  // the valid sensors are collinear: the roll about their line is undetermined
    }
  }
  const Eigen::Quaterniond q_fit = best_rotation(H, 0.5 * (scatter_body.trace() + frame_spread));
  const Eigen::Matrix3d R = q_fit.toRotationMatrix();
  const Eigen::Vector3d t = c_frame - R * c_body;
  if (auto pose = Pose::from_quaternion(q_fit, t)) last_fit_ = *pose;

  // Position part.
  double sum_r2 = 0.0;
  double chi2 = 0.0;
  for (std::size_t i = 0; i < count_; ++i) {
    if (std::isnan(sigma2_mm2_[i])) continue;
    const double r = (snapshot.sensors[i].p_mm - (R * p_body_mm_[i] + t)).norm();
    residuals_mm_[i] = r;
    sum_r2 += r * r;
    chi2 += r * r / sigma2_mm2_[i];
  }
  last_chi2_ = chi2;
  const auto nd = static_cast<double>(n);
  const double rms = std::sqrt(sum_r2 / nd);
  const bool noise_mode = !(options_.threshold.fixed > 0.0);

  // Orientation sensors: fitted, with a finite reading, on a body with known orientations.
  std::size_t k = 0;
  if (!q_body_sensor_.empty()) {
    for (std::size_t i = 0; i < count_; ++i) {
      const SensorReading& s = snapshot.sensors[i];
      if (!std::isnan(sigma2_mm2_[i]) && s.has_orientation && s.q.coeffs().allFinite() && s.q.norm() > 0.5) ++k;
    }
  }
  const std::size_t tests = 1 + k;

  out.evaluated = true;
  out.statistic = rms;
  bool position_fired = false;
  if (noise_mode) {
    const double q_pos = position_quantile(n, tests);
    position_fired = chi2 > q_pos;
    out.threshold = sum_r2 > 0.0 ? std::sqrt(q_pos * sum_r2 / (nd * chi2)) : std::sqrt(q_pos * (sigma2_sum / nd) / nd);
  } else {
    out.threshold = options_.threshold.fixed;
    position_fired = rms > out.threshold;
  }

  bool orientation_fired = false;
  if (k > 0) {
    // Covariance of the fit's rotation error (rad^2, snapshot frame): R M_body^-1 R^T.
    Eigen::Matrix3d inertia = Eigen::Matrix3d::Zero();
    for (std::size_t i = 0; i < count_; ++i) {
      if (std::isnan(sigma2_mm2_[i])) continue;
      const Eigen::Vector3d a = p_body_mm_[i] - c_body;
      inertia += (a.squaredNorm() * Eigen::Matrix3d::Identity() - a * a.transpose()) / sigma2_mm2_[i];
    }
    const Eigen::Matrix3d C = R * inertia.inverse() * R.transpose();
    const double q_ori = noise_mode ? q_ori_[tests] : kNaN;
    for (std::size_t i = 0; i < count_; ++i) {
      const SensorReading& s = snapshot.sensors[i];
      if (std::isnan(sigma2_mm2_[i]) || !s.has_orientation || !s.q.coeffs().allFinite() || !(s.q.norm() > 0.5)) {
        continue;
      }
      const Eigen::Quaterniond q_pred = q_fit * q_body_sensor_[i];
      const Eigen::AngleAxisd residual(s.q.normalized() * q_pred.conjugate());  // R_meas R_pred^-1, angle in [0, pi]
      const double angle_deg = rad_to_deg(residual.angle());
      angles_deg_[i] = angle_deg;
      if (!(last_orientation_deg_ >= angle_deg)) last_orientation_deg_ = angle_deg;
      double threshold_deg = options_.orientation_fixed_deg;
      if (noise_mode) {
        const double s_rad = deg_to_rad(options_.noise.orientation_sigma_deg(s.range_mm));
        const Eigen::Matrix3d cov = s_rad * s_rad * Eigen::Matrix3d::Identity() + C;
        if (residual.angle() > 0.0) {
          const Eigen::Vector3d u = residual.axis();
          threshold_deg = rad_to_deg(std::sqrt(q_ori / u.dot(cov.inverse() * u)));
        } else {
          threshold_deg = rad_to_deg(std::sqrt(q_ori * cov.trace() / 3.0));
        }
      }
      angle_thresholds_deg_[i] = threshold_deg;
      if (angle_deg > threshold_deg) orientation_fired = true;
    }
  }

  out.distorted = position_fired || orientation_fired;
  if (position_fired && orientation_fired) {
    last_alarm_ = ShapeAlarm::Both;
  } else if (position_fired) {
    last_alarm_ = ShapeAlarm::Position;
  } else if (orientation_fired) {
    last_alarm_ = ShapeAlarm::Orientation;
  }
  return out;
}

}  // namespace hybridtrack::detection
