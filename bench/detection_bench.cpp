// Cost of the distortion detectors of the `detection` module (paper 2.5 and beyond): one
// evaluate() per snapshot (the EM sensors of one rigid body at one instant), for each of the
// five detectors and for their combination. Target: well under 1 us per detector per
// snapshot, so detection is negligible in a 40-144 Hz tracking loop.
//
// Synthetic data, in one frame with the EM emitter at its origin (range_mm = |p|); it is
// also the optical frame, as the optical cross-check requires. Positions in mm:
//   - bodies: the paper's plate, two sensors at (-20, 0, -5) and (83, 0, -5) mm (103 mm
//     apart), no sensor orientations; a three-sensor stylus at (0, 0, 0), (80, 0, 0) and
//     (30, 60, 0) mm with known sensor orientations (identity, 90 deg about x, 40 deg about
//     (1, 2, 3));
//   - random poses (the snapshots cycled by the memoryless detectors): a uniformly random
//     orientation, the sensor centroid uniform in the 30 mm cube centred on (0, 0, -300) mm,
//     so sensor ranges are about 250-350 mm;
//   - readings: the true sensor position plus the default NoiseModel's Gaussian noise at the
//     sensor's true range (per axis 0.29 mm at 305 mm, growing as r^4), and for the stylus the
//     true sensor orientation times a rotation of N(0, orientation_sigma_deg(range)) per axis
//     (0.1 deg at 305 mm, growing as r^3); device_quality = 0.001 (r / 305 mm)^3 sqrt(chi2_3 / 3),
//     a stand-in for the simulator's distortion-free field-fit residual; the optical pose
//     T_frame_body is the true one with its translation perturbed by N(0, 0.1 mm) per axis
//     (the detector's default optical_sigma_mm);
//   - thresholds: noise-model mode everywhere (default ThresholdPolicy: false-alarm rate 0.01
//     per snapshot and detector; default NoiseModel and options); the device-quality threshold
//     is learned with DeviceQualityDetector::learn_threshold (rate 0.01) from the per-snapshot
//     largest figure of 10,000 separate distortion-free stylus snapshots.
//   No distortion is simulated: this measures cost, not detection power. All randomness comes
//   from seeded std::mt19937_64, so every run sees the same data.
//
// What is measured: one call of Detector::evaluate(snapshot) (through the Detector interface,
// as callers use it; CombinedDetector::evaluate for the combination), on snapshots precomputed
// outside the timing. Time column: ns per evaluate, i.e. per snapshot; items_per_second:
// snapshots per second. Counters evaluated and fired: the fraction of the inputs the detector
// evaluated and fired on, from one untimed pass over all of them before the timing (fired
// near 0.01 checks that noise and thresholds agree; below it for the temporal detector, whose
// threshold also allows for 2000 mm/s^2 of acceleration; up to ~0.05 for the combination).
//   BM_PairDistance/plate         PairDistanceDetector (eq. 4) on 4096 random plate snapshots, cycled.
//   BM_Shape/positions            ShapeDetector on 4096 random stylus snapshots, cycled, with
//                                 use_orientation = false: the weighted rigid fit and the
//                                 position part only.
//   BM_Shape/orientations         The same with use_orientation = true: also the three sensors'
//                                 orientation residuals against the fit.
//   BM_OpticalCrossCheck/stylus   OpticalCrossCheckDetector on the same stylus snapshots with
//                                 their optical poses.
//   BM_DeviceQuality/stylus       DeviceQualityDetector on the same stylus snapshots.
//   BM_Temporal/stylus_path       TemporalDetector on a moving stylus: 100,000 snapshots 1/144 s
//                                 apart (694 s) along a smooth path (centroid: sinusoids of
//                                 15-25 mm amplitude at 0.17-0.31 Hz around (0, 0, -300) mm,
//                                 under 60 mm/s; orientation: a slowly varying rotation of up
//                                 to ~30 deg), with the noise above. Times must increase, so the
//                                 sequence is not cycled blindly: at its end the detector is
//                                 reset() and restarts from the first snapshot. The reset runs
//                                 inside the timed loop, once per 100,000 calls, and the two
//                                 snapshots after it are not tested (history refill).
//   BM_Combined/stylus_path       CombinedDetector of all five, in the order pair-distance
//                                 (stylus sensors 0 and 1, 80 mm apart), shape (with
//                                 orientations), optical cross-check, device quality, temporal,
//                                 on the moving-stylus sequence, reset() at its end likewise.
//                                 Time per snapshot for the five together.
//
// Run: ./build/release/bench/detection_bench (the whole suite takes about ten seconds).
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <expected>
#include <memory>
#include <numbers>
#include <optional>
#include <random>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <benchmark/benchmark.h>

#include "hybridtrack/core/pose.hpp"
#include "hybridtrack/detection/body_snapshot.hpp"
#include "hybridtrack/detection/combined_detector.hpp"
#include "hybridtrack/detection/detector.hpp"
#include "hybridtrack/detection/device_quality_detector.hpp"
#include "hybridtrack/detection/noise_model.hpp"
#include "hybridtrack/detection/optical_cross_check_detector.hpp"
#include "hybridtrack/detection/pair_distance_detector.hpp"
#include "hybridtrack/detection/shape_detector.hpp"
#include "hybridtrack/detection/temporal_detector.hpp"

namespace {

namespace det = hybridtrack::detection;
using hybridtrack::Pose;

// --- synthetic data ------------------------------------------------------------------------

const Eigen::Vector3d kCentre(0.0, 0.0, -300.0);  // where the bodies sit (emitter at the origin, mm)
constexpr double kCentreJitterMm = 15.0;          // random poses: centroid within +-15 mm per axis
constexpr double kOpticalSigmaMm = 0.1;           // optical pose translation noise per axis (mm)
constexpr std::size_t kRandomSnapshots = 4096;    // cycled by the memoryless detectors
constexpr std::size_t kPathSnapshots = 100000;    // the moving-stylus sequence
constexpr double kPathRateHz = 144.0;             // its sampling rate
constexpr std::size_t kTrainingSnapshots = 10000;  // for the device-quality threshold
constexpr double kFalseAlarmRate = 0.01;           // per snapshot and detector (the default policy's)

double deg_to_rad(double deg) { return deg * std::numbers::pi / 180.0; }

Eigen::Quaterniond axis_angle_deg(double deg, const Eigen::Vector3d& axis) {
  return Eigen::Quaterniond(Eigen::AngleAxisd(deg_to_rad(deg), axis.normalized()));
}

/// exp of a rotation vector (rad) as a unit quaternion.
Eigen::Quaterniond exp_so3(const Eigen::Vector3d& r) {
  const double angle = r.norm();
  if (angle < 1e-15) return Eigen::Quaterniond::Identity();
  return Eigen::Quaterniond(Eigen::AngleAxisd(angle, r / angle));
}

/// The paper's plate: two sensors 103 mm apart, orientations unknown.
det::RigidBody plate() {
  det::RigidBody body;
  body.name = "Plate";
  body.sensors = {"left", "right"};
  body.p_sensor_in_body_mm = {Eigen::Vector3d(-20.0, 0.0, -5.0), Eigen::Vector3d(83.0, 0.0, -5.0)};
  return body;
}

/// A three-sensor stylus (sensors 80, 67 and 78 mm apart) with known sensor orientations.
det::RigidBody stylus() {
  det::RigidBody body;
  body.name = "Stylus";
  body.sensors = {"s0", "s1", "s2"};
  body.p_sensor_in_body_mm = {Eigen::Vector3d(0.0, 0.0, 0.0), Eigen::Vector3d(80.0, 0.0, 0.0),
                              Eigen::Vector3d(30.0, 60.0, 0.0)};
  body.q_body_sensor = {Eigen::Quaterniond::Identity(), axis_angle_deg(90.0, Eigen::Vector3d::UnitX()),
                        axis_angle_deg(40.0, Eigen::Vector3d(1.0, 2.0, 3.0))};
  return body;
}

Eigen::Vector3d centroid_of(const det::RigidBody& body) {
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  for (const Eigen::Vector3d& p : body.p_sensor_in_body_mm) c += p;
  return c / static_cast<double>(body.p_sensor_in_body_mm.size());
}

/// Snapshots of one body; `snapshots[k].sensors` views `readings[k * n, (k + 1) * n)`.
/// Move-only: the views point into `readings`' buffer, which a move keeps.
struct Snapshots {
  Snapshots() = default;
  Snapshots(const Snapshots&) = delete;
  Snapshots& operator=(const Snapshots&) = delete;
  Snapshots(Snapshots&&) = default;
  Snapshots& operator=(Snapshots&&) = default;

  std::vector<det::SensorReading> readings;
  std::vector<det::BodySnapshot> snapshots;
};

/// Distortion-free stand-in for the device's field-fit residual at `range_mm` (dimensionless).
double clean_quality(std::mt19937_64& rng, double range_mm) {
  std::chi_squared_distribution<double> chi2(3.0);
  return 0.001 * std::pow(range_mm / 305.0, 3.0) * std::sqrt(chi2(rng) / 3.0);
}

/// Appends the noisy readings and the noisy optical pose of `body` at the true pose
/// (q, centroid at `centroid`) at time `t_s`; the sensor views are set by `finish`.
void add_snapshot(const det::RigidBody& body, const det::NoiseModel& noise, const Eigen::Quaterniond& q,
                  const Eigen::Vector3d& centroid, double t_s, std::mt19937_64& rng, Snapshots& out) {
  std::normal_distribution<double> gauss(0.0, 1.0);
  const Eigen::Vector3d t = centroid - q * centroid_of(body);  // T_frame_body = (q, t)
  for (std::size_t i = 0; i < body.p_sensor_in_body_mm.size(); ++i) {
    const Eigen::Vector3d p_true = q * body.p_sensor_in_body_mm[i] + t;
    det::SensorReading r;
    r.valid = true;
    r.range_mm = p_true.norm();
    r.p_mm = p_true + noise.sigma_mm(r.range_mm) * Eigen::Vector3d(gauss(rng), gauss(rng), gauss(rng));
    if (!body.q_body_sensor.empty()) {
      const Eigen::Vector3d n = deg_to_rad(noise.orientation_sigma_deg(r.range_mm)) *
                                Eigen::Vector3d(gauss(rng), gauss(rng), gauss(rng));
      r.has_orientation = true;
      r.q = (q * body.q_body_sensor[i] * exp_so3(n)).normalized();
    }
    r.device_quality = clean_quality(rng, r.range_mm);
    out.readings.push_back(r);
  }
  det::BodySnapshot s;
  s.t_s = t_s;
  s.T_frame_body_optical =
      Pose::from_quaternion(q, t + kOpticalSigmaMm * Eigen::Vector3d(gauss(rng), gauss(rng), gauss(rng))).value();
  out.snapshots.push_back(s);
}

/// Points every snapshot at its `n` readings (once all are in place).
void finish(Snapshots& s, std::size_t n) {
  for (std::size_t k = 0; k < s.snapshots.size(); ++k) {
    s.snapshots[k].sensors = std::span<const det::SensorReading>(s.readings.data() + k * n, n);
  }
}

/// `count` snapshots of `body` at random poses around kCentre, 1/144 s apart (the memoryless
/// detectors ignore the time).
Snapshots random_snapshots(const det::RigidBody& body, std::size_t count, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> gauss(0.0, 1.0);
  std::uniform_real_distribution<double> jitter(-kCentreJitterMm, kCentreJitterMm);
  const det::NoiseModel noise;
  Snapshots s;
  s.readings.reserve(count * body.sensors.size());
  s.snapshots.reserve(count);
  for (std::size_t k = 0; k < count; ++k) {
    const Eigen::Quaterniond q = Eigen::Quaterniond(gauss(rng), gauss(rng), gauss(rng), gauss(rng)).normalized();
    const Eigen::Vector3d c = kCentre + Eigen::Vector3d(jitter(rng), jitter(rng), jitter(rng));
    add_snapshot(body, noise, q, c, static_cast<double>(k) / kPathRateHz, rng, s);
  }
  finish(s, body.sensors.size());
  return s;
}

/// The moving stylus: kPathSnapshots snapshots at kPathRateHz along a smooth path.
Snapshots path_snapshots(const det::RigidBody& body, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  const det::NoiseModel noise;
  const double w = 2.0 * std::numbers::pi;
  const Eigen::Quaterniond q0 = axis_angle_deg(30.0, Eigen::Vector3d(1.0, 1.0, 0.0));
  Snapshots s;
  s.readings.reserve(kPathSnapshots * body.sensors.size());
  s.snapshots.reserve(kPathSnapshots);
  for (std::size_t k = 0; k < kPathSnapshots; ++k) {
    const double t = static_cast<double>(k) / kPathRateHz;
    const Eigen::Vector3d c = kCentre + Eigen::Vector3d(25.0 * std::sin(w * 0.31 * t),
                                                        25.0 * std::sin(w * 0.23 * t + 1.0),
                                                        15.0 * std::sin(w * 0.17 * t + 2.0));
    const Eigen::Vector3d r(0.4 * std::sin(w * 0.11 * t), 0.3 * std::sin(w * 0.07 * t + 0.5),
                            0.5 * std::sin(w * 0.05 * t + 1.0));  // rad
    add_snapshot(body, noise, q0 * exp_so3(r), c, t, rng, s);
  }
  finish(s, body.sensors.size());
  return s;
}

const Snapshots& plate_random() {
  static const Snapshots s = random_snapshots(plate(), kRandomSnapshots, 1);
  return s;
}

const Snapshots& stylus_random() {
  static const Snapshots s = random_snapshots(stylus(), kRandomSnapshots, 2);
  return s;
}

const Snapshots& stylus_path() {
  static const Snapshots s = path_snapshots(stylus(), 3);
  return s;
}

/// The device-quality threshold learned from separate distortion-free stylus snapshots.
hybridtrack::Result<double> learned_quality_threshold() {
  const Snapshots train = random_snapshots(stylus(), kTrainingSnapshots, 4);
  std::vector<double> largest;
  largest.reserve(train.snapshots.size());
  for (const det::BodySnapshot& snap : train.snapshots) {
    double m = 0.0;
    for (const det::SensorReading& r : snap.sensors) m = std::max(m, r.device_quality);
    largest.push_back(m);
  }
  return det::DeviceQualityDetector::learn_threshold(largest, kFalseAlarmRate);
}

// --- detectors, built per benchmark run (outside the timing) --------------------------------

hybridtrack::Result<std::unique_ptr<det::ShapeDetector>> make_shape(bool use_orientation) {
  det::ShapeOptions options;
  options.use_orientation = use_orientation;
  return det::ShapeDetector::create(stylus(), options);
}

hybridtrack::Result<std::unique_ptr<det::DeviceQualityDetector>> make_quality() {
  static const hybridtrack::Result<double> threshold = learned_quality_threshold();
  if (!threshold) return std::unexpected(threshold.error());
  return det::DeviceQualityDetector::create(*threshold);
}

/// All five on the stylus, in the order of the header comment.
hybridtrack::Result<det::CombinedDetector> make_combined() {
  std::vector<std::unique_ptr<det::Detector>> all;
  auto pair = det::PairDistanceDetector::create(stylus());  // sensors 0 and 1
  if (!pair) return std::unexpected(pair.error());
  all.push_back(std::move(*pair));
  auto shape = make_shape(true);
  if (!shape) return std::unexpected(shape.error());
  all.push_back(std::move(*shape));
  auto optical = det::OpticalCrossCheckDetector::create(stylus());
  if (!optical) return std::unexpected(optical.error());
  all.push_back(std::move(*optical));
  auto quality = make_quality();
  if (!quality) return std::unexpected(quality.error());
  all.push_back(std::move(*quality));
  auto temporal = det::TemporalDetector::create(stylus());
  if (!temporal) return std::unexpected(temporal.error());
  all.push_back(std::move(*temporal));
  return det::CombinedDetector::create(std::move(all));
}

// --- the timing loop ------------------------------------------------------------------------

bool evaluated(const det::Decision& d) { return d.evaluated; }
bool fired(const det::Decision& d) { return d.evaluated && d.distorted; }
bool evaluated(const det::CombinedDecision& d) { return d.evaluated != 0; }
bool fired(const det::CombinedDecision& d) { return d.distorted; }

/// Times `detector.evaluate` over `inputs`, cycled; with `reset_at_end` the detector is
/// reset each time the sequence starts again (time-ordered detectors).
template <class D>
void time_evaluate(benchmark::State& state, D& detector, const Snapshots& inputs, bool reset_at_end) {
  const std::vector<det::BodySnapshot>& snaps = inputs.snapshots;
  const std::size_t n = snaps.size();

  std::size_t n_evaluated = 0;  // untimed pass: what the inputs make the detector do
  std::size_t n_fired = 0;
  for (const det::BodySnapshot& snap : snaps) {
    const auto d = detector.evaluate(snap);
    n_evaluated += evaluated(d) ? 1 : 0;
    n_fired += fired(d) ? 1 : 0;
  }
  detector.reset();

  std::size_t i = 0;
  for (auto _ : state) {
    auto d = detector.evaluate(snaps[i]);
    benchmark::DoNotOptimize(d);
    if (++i == n) {
      i = 0;
      if (reset_at_end) detector.reset();
    }
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations()));
  state.counters["evaluated"] = static_cast<double>(n_evaluated) / static_cast<double>(n);
  state.counters["fired"] = static_cast<double>(n_fired) / static_cast<double>(n);
}

/// Times a detector from a factory result, or reports the factory's error.
template <class P>
void time_detector(benchmark::State& state, hybridtrack::Result<P> made, const Snapshots& inputs,
                   bool reset_at_end) {
  if (!made) {
    state.SkipWithError(made.error().message.c_str());
    return;
  }
  det::Detector& detector = **made;  // through the interface, as callers use it
  time_evaluate(state, detector, inputs, reset_at_end);
}

// --- benchmarks -----------------------------------------------------------------------------

void BM_PairDistance(benchmark::State& state) {
  time_detector(state, det::PairDistanceDetector::create(plate()), plate_random(), false);
}
BENCHMARK(BM_PairDistance)->Name("BM_PairDistance/plate");

void BM_Shape(benchmark::State& state, bool use_orientation) {
  time_detector(state, make_shape(use_orientation), stylus_random(), false);
}
BENCHMARK_CAPTURE(BM_Shape, positions, false);
BENCHMARK_CAPTURE(BM_Shape, orientations, true);

void BM_OpticalCrossCheck(benchmark::State& state) {
  time_detector(state, det::OpticalCrossCheckDetector::create(stylus()), stylus_random(), false);
}
BENCHMARK(BM_OpticalCrossCheck)->Name("BM_OpticalCrossCheck/stylus");

void BM_DeviceQuality(benchmark::State& state) {
  time_detector(state, make_quality(), stylus_random(), false);
}
BENCHMARK(BM_DeviceQuality)->Name("BM_DeviceQuality/stylus");

void BM_Temporal(benchmark::State& state) {
  time_detector(state, det::TemporalDetector::create(stylus()), stylus_path(), true);
}
BENCHMARK(BM_Temporal)->Name("BM_Temporal/stylus_path");

void BM_Combined(benchmark::State& state) {
  auto combined = make_combined();
  if (!combined) {
    state.SkipWithError(combined.error().message.c_str());
    return;
  }
  time_evaluate(state, *combined, stylus_path(), true);
}
BENCHMARK(BM_Combined)->Name("BM_Combined/stylus_path");

}  // namespace
