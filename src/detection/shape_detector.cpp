#include "hybridtrack/detection/shape_detector.hpp"

#include <fmt/format.h>

#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <Eigen/SVD>
#include <cmath>
#include <exception>
#include <optional>
#include <utility>

#include "hybridtrack/core/numbers.hpp"
#include "hybridtrack/detection/quantiles.hpp"
#include "hybridtrack/registration/quaternion_fit.hpp"

namespace hybridtrack::detection {
namespace {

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
  const Eigen::Quaterniond q_fit = registration::best_rotation(H, 0.5 * (scatter_body.trace() + frame_spread));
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
          const Eigen::Vector3d& u = residual.axis();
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
