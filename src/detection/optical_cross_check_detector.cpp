#include "hybridtrack/detection/optical_cross_check_detector.hpp"

#include <fmt/format.h>

#include <cmath>
#include <optional>
#include <utility>

#include "hybridtrack/detection/quantiles.hpp"

namespace hybridtrack::detection {

Result<std::unique_ptr<OpticalCrossCheckDetector>> OpticalCrossCheckDetector::create(
    const RigidBody& body, const OpticalCrossCheckOptions& options) {
  if (auto r = validate_position_count(body); !r) return std::unexpected(r.error());
  const std::size_t n = body.p_sensor_in_body_mm.size();
  for (std::size_t i = 0; i < n; ++i) {
    if (!body.p_sensor_in_body_mm[i].allFinite()) {
      return fail(ErrorCode::InvalidArgument,
                  fmt::format("body '{}': position of sensor {} ('{}') is not finite: ({}, {}, {}) mm", body.name, i,
                              body.sensors[i], body.p_sensor_in_body_mm[i].x(), body.p_sensor_in_body_mm[i].y(),
                              body.p_sensor_in_body_mm[i].z()));
    }
  }
  if (auto r = validate(options.noise); !r) return std::unexpected(r.error());
  if (auto r = validate(options.threshold); !r) return std::unexpected(r.error());
  if (!std::isfinite(options.optical_sigma_mm) || options.optical_sigma_mm < 0.0) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("optical_sigma_mm {} must be finite and >= 0", options.optical_sigma_mm));
  }
  if (!std::isfinite(options.calibration_residual_mm) || options.calibration_residual_mm < 0.0) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("calibration_residual_mm {} must be finite and >= 0", options.calibration_residual_mm));
  }

  if (!(options.smoothing > 0.0 && options.smoothing <= 1.0)) {
    return fail(ErrorCode::InvalidArgument, fmt::format("smoothing {} is not in (0, 1]", options.smoothing));
  }
  if (!std::isfinite(options.max_gap_s) || !(options.max_gap_s > 0.0)) {
    return fail(ErrorCode::InvalidArgument, fmt::format("max_gap_s {} must be finite and > 0", options.max_gap_s));
  }

  std::vector<double> chi3_root_by_count;
  if (options.threshold.fixed == 0.0) {
    // With a smoothed part the two parts share alpha (union bound).
    const double alpha = options.threshold.false_alarm_rate / (options.smoothing < 1.0 ? 2.0 : 1.0);
    chi3_root_by_count.assign(n + 1, 0.0);
    for (std::size_t m = 1; m <= n; ++m) {
      const double alpha_m = -std::expm1(std::log1p(-alpha) / static_cast<double>(m));  // Sidak share
      chi3_root_by_count[m] = std::sqrt(chi_square_upper_quantile(3.0, alpha_m));
    }
  }
  return std::unique_ptr<OpticalCrossCheckDetector>(
      new OpticalCrossCheckDetector(body.p_sensor_in_body_mm, options, std::move(chi3_root_by_count)));
}

OpticalCrossCheckDetector::OpticalCrossCheckDetector(std::vector<Eigen::Vector3d> p_sensor_in_body_mm,
                                                     const OpticalCrossCheckOptions& options,
                                                     std::vector<double> chi3_root_by_count)
    : p_sensor_in_body_mm_(std::move(p_sensor_in_body_mm)),
      options_(options),
      chi3_root_by_count_(std::move(chi3_root_by_count)),
      smoothed_(p_sensor_in_body_mm_.size()) {}

void OpticalCrossCheckDetector::reset() {
  for (Smoothed& s : smoothed_) s.active = false;
  held_t_optical_s_ = std::numeric_limits<double>::quiet_NaN();
}

Decision OpticalCrossCheckDetector::evaluate(const BodySnapshot& snapshot) {
  if (!snapshot.T_frame_body_optical) return Decision{};
  if (std::isnan(snapshot.t_optical_s)) return judge(snapshot);
  if (snapshot.t_optical_s == held_t_optical_s_) return held_;  // the same frame: its decision
  BodySnapshot at_frame = snapshot;
  at_frame.t_s = snapshot.t_optical_s;
  at_frame.sensors = snapshot.sensors_at_optical;
  held_ = judge(at_frame);
  held_t_optical_s_ = snapshot.t_optical_s;
  return held_;
}

Decision OpticalCrossCheckDetector::judge(const BodySnapshot& snapshot) {
  Decision d;
  if (!snapshot.T_frame_body_optical || snapshot.sensors.size() != p_sensor_in_body_mm_.size()) return d;
  std::size_t valid = 0;
  for (const SensorReading& r : snapshot.sensors) valid += r.has_position() ? 1 : 0;
  if (valid == 0) return d;

  const Pose& T_opt_body = *snapshot.T_frame_body_optical;
  const bool fixed = options_.threshold.fixed > 0.0;
  const double k = fixed ? 0.0 : chi3_root_by_count_[valid];
  const double optical_var = options_.optical_sigma_mm * options_.optical_sigma_mm;
  const bool smoothing = !fixed && options_.smoothing < 1.0;
  const double lambda = options_.smoothing;
  double best_ratio = -1.0;
  double max_error = 0.0;
  for (std::size_t i = 0; i < snapshot.sensors.size(); ++i) {
    const SensorReading& r = snapshot.sensors[i];
    if (!r.has_position()) continue;
    const Eigen::Vector3d p_predicted = T_opt_body * p_sensor_in_body_mm_[i];
    const Eigen::Vector3d e = r.p_mm - p_predicted;
    const double error = e.norm();
    const double sigma_em = options_.noise.sigma_mm(r.range_mm);
    double threshold = options_.threshold.fixed;
    if (!fixed) threshold = k * std::sqrt(sigma_em * sigma_em + optical_var) + options_.calibration_residual_mm;
    const double ratio = error / threshold;  // threshold > 0: fixed > 0 or k, sigma_floor > 0
    if (ratio > best_ratio) {
      best_ratio = ratio;
      d.statistic = error;
      d.threshold = threshold;
    }
    max_error = std::fmax(max_error, error);
    if (smoothing) {
      Smoothed& s = smoothed_[i];
      if (!s.active || !(snapshot.t_s > s.t_s) || snapshot.t_s - s.t_s > options_.max_gap_s) {
        s.active = true;
        s.mean_mm = e;
        s.variance_factor = 1.0;
      } else {
        s.mean_mm = (1.0 - lambda) * s.mean_mm + lambda * e;
        s.variance_factor = (1.0 - lambda) * (1.0 - lambda) * s.variance_factor + lambda * lambda;
      }
      s.t_s = snapshot.t_s;
      const double mean_error = s.mean_mm.norm();
      const double mean_threshold =
          k * std::sqrt(s.variance_factor * sigma_em * sigma_em + optical_var) + options_.calibration_residual_mm;
      if (mean_error / mean_threshold > best_ratio) {
        best_ratio = mean_error / mean_threshold;
        d.statistic = mean_error;
        d.threshold = mean_threshold;
      }
    }
  }
  d.evaluated = true;
  d.distorted = d.statistic > d.threshold;
  d.error_estimate_mm = max_error;
  return d;
}

}  // namespace hybridtrack::detection
