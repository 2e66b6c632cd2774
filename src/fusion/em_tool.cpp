#include "hybridtrack/fusion/em_tool.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include "hybridtrack/core/numbers.hpp"
#include "hybridtrack/registration/quaternion_fit.hpp"

namespace hybridtrack::fusion {
namespace {

constexpr std::size_t kPairDistance = 0, kShape = 1, kCrossCheck = 2, kQuality = 3;

}  // namespace

Result<EmToolMeasurer> EmToolMeasurer::create(const detection::RigidBody& body,
                                              const detection::DetectorSetOptions& detectors) {
  if (auto v = detection::validate_position_count(body); !v) return std::unexpected(v.error());
  const std::size_t n = body.sensors.size();
  if (!body.q_body_sensor.empty() && body.q_body_sensor.size() != n) {
    return fail(ErrorCode::InvalidArgument, fmt::format("body '{}' has {} sensor orientations for {} sensors",
                                                        body.name, body.q_body_sensor.size(), n));
  }
  if (auto v = detection::validate(detectors.noise); !v) return std::unexpected(v.error());
  EmToolMeasurer m;
  m.noise_ = detectors.noise;
  m.layout_has_orientations_ = !body.q_body_sensor.empty();
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Quaterniond q =
        body.q_body_sensor.empty() ? Eigen::Quaterniond::Identity() : body.q_body_sensor[i].normalized();
    auto T_tool_sensor = Pose::from_quaternion(q, body.p_sensor_in_body_mm[i]);
    if (!T_tool_sensor) return std::unexpected(T_tool_sensor.error().with_context(body.sensors[i]));
    m.p_tool_sensor_.push_back(body.p_sensor_in_body_mm[i]);
    m.T_sensor_tool_.push_back(T_tool_sensor->inverse());
  }
  // Only the detectors that apply to this body and to EM-only snapshots.
  std::uint32_t mask = detectors.detectors & ~(1u << kCrossCheck);
  if (n < 2) mask &= ~(1u << kPairDistance);
  if (n < 3) mask &= ~(1u << kShape);
  if (!std::isfinite(detectors.quality_threshold)) mask &= ~(1u << kQuality);
  if (mask != 0) {
    detection::DetectorSetOptions set = detectors;
    set.detectors = mask;
    auto combined = detection::make_detector_set(body, set);
    if (!combined) return std::unexpected(combined.error());
    m.detectors_ = std::make_unique<detection::CombinedDetector>(std::move(*combined));
  }
  m.readings_.resize(n);
  m.x_.resize(n);
  m.w_.resize(n);
  return m;
}

EmToolMeasurement EmToolMeasurer::measure(double t_s, std::span<const EmSensorInput> sensors) {
  EmToolMeasurement out;
  out.t_s = t_s;
  const std::size_t n = p_tool_sensor_.size();
  if (sensors.size() != n) {
    out.status = TrackingStatus::Invalid;
    return out;
  }
  std::size_t used = 0;
  bool all_corrected = true;
  double calibration_error_mm = 0.0;
  std::size_t nearest = n;  // nearest sensor with an orientation
  for (std::size_t i = 0; i < n; ++i) {
    const EmSensorInput& s = sensors[i];
    readings_[i] = s.reading;
    readings_[i].valid = judged_by_detectors(s);
    w_[i] = 0.0;
    if (!poses_tool(s)) continue;
    ++used;
    if (s.status != TrackingStatus::Ok) all_corrected = false;
    calibration_error_mm = max_or_nan(calibration_error_mm, s.calibration_error_mm);
    const double sigma = noise_.sigma_mm(s.reading.range_mm);
    w_[i] = 1.0 / (sigma * sigma);
    x_[i] = s.reading.p_mm;
    if (s.reading.has_orientation && (nearest == n || s.reading.range_mm < sensors[nearest].reading.range_mm)) {
      nearest = i;
    }
  }
  out.sensors = static_cast<std::uint16_t>(used);
  if (used == 0) return out;  // Missing

  bool posed = false;
  if (used >= 3) {
    if (const auto fit = registration::fit_rigid_weighted(p_tool_sensor_, x_, w_)) {
      out.T_ref_tool = *fit;
      double weight_sum = 0.0, spread = 0.0;
      Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
      for (std::size_t i = 0; i < n; ++i) {
        weight_sum += w_[i];
        centroid += w_[i] * p_tool_sensor_[i];
      }
      centroid /= weight_sum;
      for (std::size_t i = 0; i < n; ++i) spread += w_[i] * (p_tool_sensor_[i] - centroid).squaredNorm();
      const double s2 = spread / weight_sum;  // weighted mean squared spread (mm^2)
      out.sigma_mm = std::sqrt((1.0 / weight_sum) * (1.0 + centroid.squaredNorm() / s2));
      out.sigma_rad = std::sqrt(3.0 / (2.0 * spread));
      posed = true;
    }
  }
  if (!posed && nearest < n && layout_has_orientations_) {
    const detection::SensorReading& r = sensors[nearest].reading;
    auto T_ref_sensor = Pose::from_quaternion(r.q.normalized(), r.p_mm);
    if (T_ref_sensor) {
      out.T_ref_tool = *T_ref_sensor * T_sensor_tool_[nearest];
      const double sp = noise_.sigma_mm(r.range_mm);
      const double sr = deg_to_rad(noise_.orientation_sigma_deg(r.range_mm));
      const double lever = p_tool_sensor_[nearest].norm();
      out.sigma_mm = std::sqrt(sp * sp + sr * sr * lever * lever);
      out.sigma_rad = sr;
      posed = true;
    }
  }
  if (!posed) {
    out.status = TrackingStatus::Invalid;  // too few sensors for a pose
    return out;
  }
  out.status = all_corrected ? TrackingStatus::Ok : TrackingStatus::OutOfVolume;
  out.calibration_error_mm = calibration_error_mm;
  if (detectors_) {
    detection::BodySnapshot snapshot;
    snapshot.t_s = t_s;
    snapshot.sensors = readings_;
    const detection::CombinedDecision decision = detectors_->evaluate(snapshot);
    // Bits in kDetectorNames order: the set's k-th detector is the k-th chosen name.
    for (std::size_t k = 0; k < decision.count; ++k) {
      if (decision.reasons & (1u << k)) {
        out.reasons |= 1u << detection::detector_index(detectors_->detector(k).name());
      }
    }
    out.status = detection::status(decision, out.status);
  }
  return out;
}

}  // namespace hybridtrack::fusion
