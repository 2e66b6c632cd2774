#include "hybridtrack/detection/pair_distance_detector.hpp"

#include <cmath>
#include <exception>
#include <optional>

#include <fmt/format.h>

#include "hybridtrack/detection/quantiles.hpp"

namespace hybridtrack::detection {
namespace {

}  // namespace

PairDistanceDetector::PairDistanceDetector(std::size_t sensor_count, const PairDistanceOptions& options, double d0_mm,
                                           double z)
    : sensor_count_(sensor_count),
      i_(options.sensor_i),
      j_(options.sensor_j),
      d0_mm_(d0_mm),
      threshold_(options.threshold),
      noise_(options.noise),
      z_(z) {}

Result<std::unique_ptr<PairDistanceDetector>> PairDistanceDetector::create(const RigidBody& body,
                                                                           const PairDistanceOptions& options) {
  const std::size_t n = body.sensors.size();
  const std::size_t i = options.sensor_i;
  const std::size_t j = options.sensor_j;
  if (i >= n || j >= n) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("sensor pair ({}, {}) is out of range: body '{}' has {} sensors", i, j, body.name, n));
  }
  if (i == j) {
    return fail(ErrorCode::InvalidArgument, fmt::format("sensor pair ({}, {}) names one sensor twice", i, j));
  }
  double d0 = 0.0;
  if (options.known_distance_mm) {
    d0 = *options.known_distance_mm;
    if (!std::isfinite(d0) || d0 <= 0.0) {
      return fail(ErrorCode::InvalidArgument, fmt::format("known_distance_mm {} is not finite and > 0", d0));
    }
  } else {
    if (body.p_sensor_in_body_mm.size() != n) {
      return fail(ErrorCode::InvalidArgument,
                  fmt::format("body '{}' has {} sensor positions for {} sensors and no known_distance_mm is given",
                              body.name, body.p_sensor_in_body_mm.size(), n));
    }
    const Eigen::Vector3d& pi = body.p_sensor_in_body_mm[i];
    const Eigen::Vector3d& pj = body.p_sensor_in_body_mm[j];
    if (!pi.allFinite() || !pj.allFinite()) {
      return fail(ErrorCode::InvalidArgument,
                  fmt::format("body '{}': position of sensor {} or {} has a NaN or Inf coordinate", body.name, i, j));
    }
    d0 = (pj - pi).norm();
    if (!(d0 > 1e-9 * (1.0 + pi.norm()))) {
      return fail(ErrorCode::Degenerate,
                  fmt::format("body '{}': sensors {} and {} coincide (distance {:.3g} mm)", body.name, i, j, d0));
    }
  }
  if (auto r = validate(options.threshold); !r) return std::unexpected(r.error());
  if (auto r = validate(options.noise); !r) return std::unexpected(r.error());
  double z = 0.0;
  try {
    z = two_sided_normal_quantile(options.threshold.false_alarm_rate);
  } catch (const std::exception& ex) {
    return fail(ErrorCode::InvalidArgument, fmt::format("normal quantile for false_alarm_rate {}: {}",
                                                        options.threshold.false_alarm_rate, ex.what()));
  }
  return std::unique_ptr<PairDistanceDetector>(new PairDistanceDetector(n, options, d0, z));
}

Decision PairDistanceDetector::evaluate(const BodySnapshot& snapshot) {
  last_distance_mm_ = std::numeric_limits<double>::quiet_NaN();
  Decision out;
  if (snapshot.sensors.size() != sensor_count_) return out;
  const SensorReading& a = snapshot.sensors[i_];
  const SensorReading& b = snapshot.sensors[j_];
  if (!a.has_position() || !b.has_position()) return out;

  const double distance = (b.p_mm - a.p_mm).norm();
  last_distance_mm_ = distance;
  out.evaluated = true;
  out.statistic = std::abs(distance - d0_mm_);  // eq. 4
  if (threshold_.fixed > 0.0) {
    out.threshold = threshold_.fixed;
  } else {
    const double si = noise_.sigma_mm(a.range_mm);
    const double sj = noise_.sigma_mm(b.range_mm);
    out.threshold = z_ * std::sqrt(si * si + sj * sj);
  }
  out.distorted = out.statistic > out.threshold;
  return out;
}

}  // namespace hybridtrack::detection
