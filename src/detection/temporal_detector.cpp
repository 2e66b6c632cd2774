#include "hybridtrack/detection/temporal_detector.hpp"

#include <fmt/format.h>

#include <cmath>
#include <optional>
#include <utility>

#include "hybridtrack/detection/quantiles.hpp"

namespace hybridtrack::detection {

Result<std::unique_ptr<TemporalDetector>> TemporalDetector::create(const RigidBody& body,
                                                                   const TemporalOptions& options) {
  if (auto r = validate_position_count(body); !r) return std::unexpected(r.error());
  const std::size_t n = body.p_sensor_in_body_mm.size();
  if (auto r = validate(options.noise); !r) return std::unexpected(r.error());
  if (auto r = validate(options.threshold); !r) return std::unexpected(r.error());
  if (!std::isfinite(options.max_acceleration_mm_s2) || options.max_acceleration_mm_s2 < 0.0) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("max_acceleration_mm_s2 {} must be finite and >= 0", options.max_acceleration_mm_s2));
  }
  if (!(options.max_speed_mm_s > 0.0)) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("max_speed_mm_s {} must be > 0 (+inf: no speed test)", options.max_speed_mm_s));
  }
  if (!std::isfinite(options.max_gap_s) || options.max_gap_s <= 0.0) {
    return fail(ErrorCode::InvalidArgument, fmt::format("max_gap_s {} must be finite and > 0", options.max_gap_s));
  }

  std::vector<double> chi3_root_by_count;
  if (options.threshold.fixed == 0.0) {
    const double alpha = options.threshold.false_alarm_rate;
    chi3_root_by_count.assign(n + 1, 0.0);
    for (std::size_t m = 1; m <= n; ++m) {
      const double alpha_m = -std::expm1(std::log1p(-alpha) / static_cast<double>(m));  // Sidak share
      chi3_root_by_count[m] = std::sqrt(chi_square_upper_quantile(3.0, alpha_m));
    }
  }
  return std::unique_ptr<TemporalDetector>(new TemporalDetector(n, options, std::move(chi3_root_by_count)));
}

TemporalDetector::TemporalDetector(std::size_t sensor_count, const TemporalOptions& options,
                                   std::vector<double> chi3_root_by_count)
    : history_(sensor_count),
      options_(options),
      chi3_root_by_count_(std::move(chi3_root_by_count)),
      speed_noise_k_(std::sqrt(chi_square_upper_quantile(3.0, kSpeedTestNoiseRate))) {}

void TemporalDetector::reset() {
  for (History& h : history_) h.count = 0;
}

bool TemporalDetector::testable(const History& h, const SensorReading& reading, double t_s) const {
  return reading.has_position() && h.count == 2 && t_s > h.t_s[0] && t_s - h.t_s[0] <= options_.max_gap_s;
}

Decision TemporalDetector::evaluate(const BodySnapshot& snapshot) {
  Decision d;
  if (snapshot.sensors.size() != history_.size()) return d;
  const double t = snapshot.t_s;
  std::size_t tested = 0;
  for (std::size_t i = 0; i < history_.size(); ++i) tested += testable(history_[i], snapshot.sensors[i], t) ? 1 : 0;

  const bool fixed = options_.threshold.fixed > 0.0;
  const double k = (fixed || tested == 0) ? 0.0 : chi3_root_by_count_[tested];
  const double a_max = options_.max_acceleration_mm_s2;
  double best_ratio = -1.0;       // prediction test
  double best_step_ratio = -1.0;  // speed test
  double step_statistic = 0.0, step_threshold = 0.0;
  for (std::size_t i = 0; i < history_.size(); ++i) {
    const SensorReading& r = snapshot.sensors[i];
    if (!r.has_position()) continue;  // history kept: the gap test catches staleness
    History& h = history_[i];
    const double sigma = options_.noise.sigma_mm(r.range_mm);
    if (testable(h, r, t)) {
      const double dt = t - h.t_s[0];
      const double dt_prev = h.t_s[0] - h.t_s[1];  // > 0: history times strictly increase
      const double ratio_dt = dt / dt_prev;
      const Eigen::Vector3d p_predicted = h.p_mm[0] + ratio_dt * (h.p_mm[0] - h.p_mm[1]);
      const double error = (r.p_mm - p_predicted).norm();
      double threshold = options_.threshold.fixed;
      if (!fixed) {
        const double variance = sigma * sigma + (1.0 + ratio_dt) * (1.0 + ratio_dt) * h.sigma_mm[0] * h.sigma_mm[0] +
                                ratio_dt * ratio_dt * h.sigma_mm[1] * h.sigma_mm[1];
        threshold = k * std::sqrt(variance) + 0.5 * a_max * dt * (dt + dt_prev);
      }
      const double ratio = error / threshold;  // threshold > 0: fixed > 0 or k > 0, sigma_floor > 0
      if (ratio > best_ratio) {
        best_ratio = ratio;
        d.statistic = error;
        d.threshold = threshold;
      }
      const double step = (r.p_mm - h.p_mm[0]).norm();
      const double step_limit =  // +inf: ratio 0
          options_.max_speed_mm_s * dt + speed_noise_k_ * std::sqrt(sigma * sigma + h.sigma_mm[0] * h.sigma_mm[0]);
      const double step_ratio = step / step_limit;
      if (step_ratio > best_step_ratio) {
        best_step_ratio = step_ratio;
        step_statistic = step;
        step_threshold = step_limit;
      }
    } else if (h.count > 0 && !(t > h.t_s[0] && t - h.t_s[0] <= options_.max_gap_s)) {
      h.count = 0;  // a gap or a time that does not increase: start again from this reading
    }
    h.t_s[1] = h.t_s[0];
    h.p_mm[1] = h.p_mm[0];
    h.sigma_mm[1] = h.sigma_mm[0];
    h.t_s[0] = t;
    h.p_mm[0] = r.p_mm;
    h.sigma_mm[0] = sigma;
    h.count = h.count < 2 ? h.count + 1 : 2;
  }
  if (tested == 0) return Decision{};
  if (!(best_ratio > 1.0) && best_step_ratio > 1.0) {  // only the speed test fired: report it
    d.statistic = step_statistic;
    d.threshold = step_threshold;
  }
  d.evaluated = true;
  d.distorted = d.statistic > d.threshold;
  return d;
}

}  // namespace hybridtrack::detection
