#pragma once
/// The paper's distortion detector (2.5, eq. 4): two EM sensors on one rigid body a known
/// distance apart; a field distortion moves their readings differently, so the measured
/// distance departs from the known one.

#include <cstddef>
#include <limits>
#include <memory>
#include <optional>
#include <string_view>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/detection/body_snapshot.hpp"
#include "hybridtrack/detection/detector.hpp"
#include "hybridtrack/detection/noise_model.hpp"

namespace hybridtrack::detection {

/// Settings of `PairDistanceDetector`.
struct PairDistanceOptions {
  std::size_t sensor_i = 0;  ///< index of the first sensor of the pair (into `RigidBody::sensors`)
  std::size_t sensor_j = 1;  ///< index of the second sensor of the pair
  /// The known distance ||r_offset|| of eq. 4 (mm, > 0). Unset: ||p_j - p_i|| from
  /// `RigidBody::p_sensor_in_body_mm`.
  std::optional<double> known_distance_mm;
  ThresholdPolicy threshold;  ///< fixed mm (the paper's 0.5-2.0 mm), or a false-alarm rate per snapshot
  NoiseModel noise;           ///< EM jitter per axis as a function of range (mm)
};

/// Sensor-pair distance check, eq. 4: statistic Delta_det = | ||x_j - x_i|| - d0 | (mm),
/// with x_i, x_j the two readings in the snapshot frame and d0 the known distance.
/// Frame-independent: any rigid frame gives the same statistic.
///
/// Threshold. Fixed mode (`ThresholdPolicy::fixed` > 0): that many mm, the paper's rule.
/// Noise-model mode: with x = x_true + e, e ~ N(0, sigma^2 I) per sensor, to first order in
/// sigma / d0 the measured distance is d0 + u^T (e_j - e_i) with u the unit vector from
/// x_i to x_j, so ||x_j - x_i|| - d0 ~ N(0, sigma_i^2 + sigma_j^2), where sigma_i =
/// `NoiseModel::sigma_mm(range_i)` is the per-axis sigma at sensor i's range. The
/// two-sided normal test
///   threshold = z_{1-alpha/2} sqrt(sigma_i^2 + sigma_j^2)
/// fires with probability alpha = `false_alarm_rate` on a distortion-free reading. The
/// neglected second-order bias, (sigma_i^2 + sigma_j^2) / d0, is 0.2 % of the threshold for
/// the paper's plate at 305 mm and 2 % at 450 mm.
///
/// Not evaluated when either sensor of the pair is invalid (or has a non-finite position)
/// or when the snapshot's sensor count differs from the body's. A valid reading whose
/// `range_mm` is missing gets the noise model's floor (the strictest threshold).
/// `error_estimate_mm` stays NaN: Delta_det bounds the pair's error from below but does not
/// measure it.
class PairDistanceDetector final : public Detector {
 public:
  /// Validates the body and the options and precomputes the normal quantile. Fails on: a
  /// sensor index outside the body's sensors, equal indices, a known distance that is not
  /// finite and > 0 (or, from the geometry, a missing or non-finite position, or two
  /// coincident sensors), a negative or non-finite fixed threshold, a false-alarm rate
  /// outside (0, 1), a noise model with a non-finite exponent or a non-finite or non-positive
  /// sigma, floor or reference range.
  [[nodiscard]] static Result<std::unique_ptr<PairDistanceDetector>> create(const RigidBody& body,
                                                                            const PairDistanceOptions& options = {});

  /// "pair-distance".
  [[nodiscard]] std::string_view name() const override { return "pair-distance"; }
  /// "mm".
  [[nodiscard]] std::string_view unit() const override { return "mm"; }
  /// Judges one snapshot with eq. 4; allocation-free and deterministic.
  [[nodiscard]] Decision evaluate(const BodySnapshot& snapshot) override;

  /// The known distance d0 in use (mm).
  [[nodiscard]] double known_distance_mm() const { return d0_mm_; }
  /// The measured distance ||x_j - x_i|| of the last evaluated snapshot (mm); NaN when the
  /// last snapshot was not evaluated.
  [[nodiscard]] double last_distance_mm() const { return last_distance_mm_; }

 private:
  PairDistanceDetector(std::size_t sensor_count, const PairDistanceOptions& options, double d0_mm, double z);

  std::size_t sensor_count_;
  std::size_t i_;
  std::size_t j_;
  double d0_mm_;
  ThresholdPolicy threshold_;
  NoiseModel noise_;
  double z_;  ///< z_{1-alpha/2}
  double last_distance_mm_ = std::numeric_limits<double>::quiet_NaN();
};

}  // namespace hybridtrack::detection
