#pragma once
/// Temporal consistency: a sensor on a hand-held or robot-held tool moves smoothly, so a
/// reading that leaves the constant-velocity prediction from the last two, or implies an
/// impossible speed, points at a change of the field (a distorter moved in, or the tool
/// moved into a distorted region). Not in the paper. It sees changes, not a steady
/// distortion: the history follows whatever the readings do.

#include <Eigen/Core>
#include <array>
#include <cstddef>
#include <memory>
#include <string_view>
#include <vector>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/detection/body_snapshot.hpp"
#include "hybridtrack/detection/detector.hpp"
#include "hybridtrack/detection/noise_model.hpp"

namespace hybridtrack::detection {

/// The speed test's noise allowance is the step that two distortion-free readings' noise
/// exceeds with this probability (per sensor and snapshot).
inline constexpr double kSpeedTestNoiseRate = 1e-5;

/// Settings of `TemporalDetector`.
struct TemporalOptions {
  NoiseModel noise;           ///< EM jitter per axis as a function of range (mm)
  ThresholdPolicy threshold;  ///< fixed mm for the prediction error, or a false-alarm rate per snapshot
  /// Largest acceleration of a distortion-free sensor (mm/s^2), finite and >= 0; it widens
  /// the noise-model threshold (not the fixed one).
  double max_acceleration_mm_s2 = 2000.0;
  /// Largest speed of a distortion-free sensor (mm/s), > 0; +inf switches the speed test off.
  double max_speed_mm_s = 1000.0;
  /// History older than this (s) is dropped, finite and > 0.
  double max_gap_s = 0.1;
};

/// Compares each sensor's reading with the constant-velocity prediction from its last two
/// valid readings.
///
/// With history x1 (time t1, the latest) and x2 (t2) and the reading x at t:
/// dt = t - t1, dt_prev = t1 - t2, r = dt / dt_prev, predicted = x1 + r (x1 - x2), and
/// e = |x - predicted| (mm).
///
/// Noise. With independent per-axis noise n, n1, n2 on the three readings (sigma, sigma_1,
/// sigma_2 from the noise model at their ranges), the prediction error of a distortion-free
/// constant-velocity path is n - (1 + r) n1 + r n2: Gaussian with per-axis variance
/// V = sigma^2 + (1 + r)^2 sigma_1^2 + r^2 sigma_2^2 (= sigma^2 (1 + (1 + r)^2 + r^2) when
/// all sigmas are equal), so e / sqrt(V) is chi-distributed with 3 degrees of freedom.
/// Acceleration. For a path with |acceleration| <= A the constant-velocity prediction is off
/// by at most b = A dt (dt + dt_prev) / 2 (Taylor with integral remainder:
/// x(t) - x1 - v1 dt and r (x1 - x2 - v1 dt_prev) are bounded by A dt^2 / 2 and
/// r A dt_prev^2 / 2; a constant acceleration reaches the bound). This is twice
/// A dt^2 / 2 at even spacing: the velocity is itself estimated from x1 - x2.
/// Threshold. Noise-model mode: with m sensors tested, each gets the Sidak share
/// alpha' = 1 - (1 - alpha)^(1/m) (the sensors' noise is independent) and
///   t_i = sqrt(chi2_{1-alpha'}(3)) sqrt(V_i) + b_i,
/// so a distortion-free snapshot fires with probability alpha when A = 0 and the path has
/// constant velocity, and at most alpha for any path within A (e <= |noise| + b).
/// Fixed mode: t_i = `ThresholdPolicy::fixed` (mm).
/// Speed. A sensor whose step |x - x1| exceeds max_speed_mm_s * dt + s_i fires too, in both
/// modes, where s_i = sqrt(chi2_{1-q}(3)) sqrt(sigma^2 + sigma_1^2) is the step the two readings'
/// noise reaches with probability q = `kSpeedTestNoiseRate` (5.1 sigma): a sensor slower than
/// the limit fires this test with probability at most q, which adds at most q per sensor to
/// the rate above. Without the allowance far readings would fire it on noise alone (at 600 mm
/// and 144 Hz the step noise is about 12 mm, the limit's 1000 mm/s 7 mm).
///
/// Decision: the detector fires when some sensor fails either test. `statistic` and
/// `threshold` are e_k and t_k of the sensor k with the largest e_i / t_i, except when only
/// the speed test fired: then they are the step |x - x1| and max_speed_mm_s * dt of the
/// sensor with the largest step-to-limit ratio. So `distorted == statistic > threshold`.
/// `error_estimate_mm` is NaN.
///
/// History. Per sensor, the last two valid readings (valid, finite position) with their
/// times and noise sigmas, preallocated for the body. An invalid reading leaves it as it is.
/// A reading more than max_gap_s after the latest one drops it; a time not after the latest
/// one (t <= t1, or NaN) also drops it; in both cases the reading starts the new history.
/// A sensor is tested only with two readings of history, so after a drop or `reset()` it
/// is tested again from its third reading. Every valid reading enters the history,
/// distorted or not. Not evaluated when no sensor was tested or the snapshot's sensor
/// count differs from the body's (the history is then not touched).
class TemporalDetector final : public Detector {
 public:
  /// Validates the body (at least one sensor, names and positions of equal count) and the
  /// options (finite values, sigmas > 0, rates in (0, 1)); preallocates the history and
  /// precomputes the quantiles.
  [[nodiscard]] static Result<std::unique_ptr<TemporalDetector>> create(const RigidBody& body,
                                                                        const TemporalOptions& options = {});

  /// "temporal".
  [[nodiscard]] std::string_view name() const override { return "temporal"; }
  /// "mm".
  [[nodiscard]] std::string_view unit() const override { return "mm"; }
  /// Judges one snapshot (any frame, as long as it stays the same) and updates the
  /// history; allocation-free. Snapshots must come in time order.
  [[nodiscard]] Decision evaluate(const BodySnapshot& snapshot) override;
  /// Forgets every sensor's history.
  void reset() override;

 private:
  /// The last two valid readings of one sensor; [0] is the latest.
  struct History {
    std::size_t count = 0;
    std::array<double, 2> t_s{};
    std::array<Eigen::Vector3d, 2> p_mm{Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero()};
    std::array<double, 2> sigma_mm{};
  };

  TemporalDetector(std::size_t sensor_count, const TemporalOptions& options, std::vector<double> chi3_root_by_count);
  /// True when `reading` at `t_s` is tested against `h` (two readings, no gap, time increases).
  [[nodiscard]] bool testable(const History& h, const SensorReading& reading, double t_s) const;

  std::vector<History> history_;
  TemporalOptions options_;
  /// sqrt(chi2_{1-alpha'}(3)) for m = index sensors tested (index 0 unused; empty in fixed mode).
  std::vector<double> chi3_root_by_count_;
  double speed_noise_k_;  ///< sqrt(chi2_{1-kSpeedTestNoiseRate}(3))
};

}  // namespace hybridtrack::detection
