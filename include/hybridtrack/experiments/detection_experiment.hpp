#pragma once
/// The distortion-detection experiment in the simulated world (paper 2.5 and 3.2, and the
/// detectors beyond it): every EM cycle, each tool's sensors are corrected with a
/// calibration into the optical frame, judged by the detectors and by the paper's
/// two-sensor check, and compared with the truth.
///
/// Truth. A reading's systematic error is the distance between the corrected NOISE-FREE
/// reading (`SimulatedWorld::noise_free_reading`, corrected like the real one) and the
/// sensor's true position in the optical frame: what the static correction left, plus what
/// the environment changed since the calibration (a moved distorter, a tilted table). Noise
/// is not part of it: the error bound carries the noise, detection is about distortion.
/// A body's error is the largest over its valid sensors.

#include <array>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <limits>
#include <string>
#include <string_view>
#include <vector>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/core/tool_definition.hpp"
#include "hybridtrack/detection/body_snapshot.hpp"
#include "hybridtrack/detection/detector_set.hpp"
#include "hybridtrack/detection/noise_model.hpp"
#include "hybridtrack/field/calibration.hpp"
#include "hybridtrack/sim/world.hpp"

namespace hybridtrack::experiments {

/// The detectors the experiment knows, in this order (bit k of `DetectionRecord::reasons`).
using detection::detector_index;
using detection::kDetectorCount;
using detection::kDetectorNames;

/// Settings of `run_detection_experiment`.
struct DetectionExperimentOptions {
  /// Detectors to run (names of `kDetectorNames`); empty: all. Each runs on the bodies it
  /// applies to: pair-distance with >= 2 sensors (the first two), shape with >= 3,
  /// optical-cross-check on tools with LEDs, device-quality when `quality_threshold` is
  /// finite, temporal on all.
  std::vector<std::string> detectors;
  /// > 0: every mm detector uses this fixed threshold (the paper's rule; shape: RMS, temporal:
  /// prediction error). 0: thresholds from the noise model.
  double fixed_threshold_mm = 0.0;
  /// Noise-model mode: false-alarm rate per body and EM cycle of the whole combination,
  /// shared equally by the body's detectors (Bonferroni), in (0, 1).
  double false_alarm_rate = 0.02;
  /// Device-quality threshold (the device's figure); NaN leaves the detector out.
  double quality_threshold = std::numeric_limits<double>::quiet_NaN();
  /// EM jitter per axis against range; set it from the device (the scene's EM spec).
  detection::NoiseModel noise;
  /// Per-axis sigma of the optical pose at the sensor points (mm) for the cross-check.
  double optical_sigma_mm = 0.15;
  /// Bias allowance of the cross-check (mm): what the calibration leaves on distortion-free data.
  double calibration_residual_mm = 0.0;
  /// Weight of the cross-check's smoothed part (`OpticalCrossCheckOptions::smoothing`); 1: off.
  double cross_check_smoothing = 0.2;
  /// The paper's baseline: eq. 4 on the first two sensors with this fixed threshold (mm).
  double paper_threshold_mm = 1.0;
  /// The optical pose at an EM time is interpolated between the bracketing optical frames
  /// when both are Ok and at most this many optical periods apart (a system that delays EM
  /// output by one optical frame can do this); otherwise the body has no optical pose.
  double max_optical_gap_periods = 2.5;
  /// Time of the environment the calibration saw (s): a distorter or emitter placed as then
  /// counts as "as calibrated".
  double reference_time_s = 0.0;
  /// Evaluate EM cycles with t in [t_from_s, t_to_s) (s).
  double t_from_s = 0.0;
  double t_to_s = std::numeric_limits<double>::infinity();
  /// Called now and then with the time reached and the end time (s); may be empty.
  std::function<void(double t_s, double total_s)> progress;
};

/// One tool with EM sensors, as the experiment judges it.
struct ExperimentBody {
  ToolDefinition tool;                    ///< the engine's tool (`simdevices::make_sim_session`)
  std::size_t tool_index = 0;             ///< into `Scene::tools`
  detection::RigidBody body;              ///< `detection::rigid_body_of(tool)`
  std::vector<std::size_t> sensor_index;  ///< per body sensor: its channel, an index into `SimulatedWorld::em_sensors()`
  std::uint32_t active = 0;               ///< bit k: detector k runs on this body
  std::array<double, kDetectorCount> false_alarm_share{};  ///< noise-model rate given to each active detector
};

/// One detector's outcome on one body at one cycle (compact).
struct DetectorOutcome {
  bool evaluated = false;
  bool fired = false;
  float statistic = std::numeric_limits<float>::quiet_NaN();  ///< detector's unit
  float threshold = std::numeric_limits<float>::quiet_NaN();
  /// statistic / threshold, or for shape the larger of that and the orientation part's
  /// largest angle / threshold: the detector fires when score > 1 (for ROC sweeps).
  float score = std::numeric_limits<float>::quiet_NaN();
};

/// One body at one EM cycle.
struct DetectionRecord {
  double t_s = 0.0;                 ///< EM device time (s)
  std::uint32_t body = 0;           ///< index into `DetectionExperiment::bodies`
  std::uint16_t valid_sensors = 0;  ///< readings Ok from the device and inside the calibrated volume
  bool optical = false;             ///< an optical pose was available for the cross-check
  /// Every distorter and the emitter were where they were at `reference_time_s`.
  bool as_calibrated = false;
  /// The emitter has moved since `reference_time_s` (the table tilted): the registration no
  /// longer holds, whatever the distorters do. Only the optical cross-check can see this.
  bool emitter_moved = false;
  bool distorted = false;                                          ///< the combination fired
  std::uint32_t reasons = 0;                                       ///< bit k: detector k (of `kDetectorNames`) fired
  float error_mm = std::numeric_limits<float>::quiet_NaN();        ///< body's systematic error (max over valid sensors)
  float first_error_mm = std::numeric_limits<float>::quiet_NaN();  ///< the first sensor's (Fig. 5's "sensor 1")
  float total_error_mm = std::numeric_limits<float>::quiet_NaN();  ///< largest error of the noisy corrected readings
  /// Distance from the nearest moved distorter (rod axis segment, sphere surface) to the
  /// first sensor / to the emitter (mm); +inf when none has moved.
  float distorter_to_sensor_mm = std::numeric_limits<float>::infinity();
  float distorter_to_emitter_mm = std::numeric_limits<float>::infinity();
  /// >= 0: this cycle is the one nearest the middle of that dwell of a moved distorter (the
  /// paper's "100 measurements", one per rod position).
  std::int32_t distorter_dwell = -1;
  std::array<DetectorOutcome, kDetectorCount> outcome{};  ///< by `kDetectorNames`
  DetectorOutcome paper;  ///< the paper's eq. 4 at `paper_threshold_mm` (first two sensors)
};

/// What the experiment produced.
struct DetectionExperiment {
  std::vector<ExperimentBody> bodies;
  std::vector<DetectionRecord> records;  ///< in time order, bodies in order within a cycle
  double em_period_s = 0.0;
  double optical_period_s = 0.0;
};

/// The tools with EM sensors as bodies and the detectors each runs (with their shares of the
/// false-alarm rate), as `run_detection_experiment` sets them up. Fails naming the option
/// when a detector name is unknown, and when no tool has an EM sensor.
[[nodiscard]] Result<std::vector<ExperimentBody>> plan_bodies(const sim::SimulatedWorld& world,
                                                              const DetectionExperimentOptions& options);

/// Runs the world from t = 0 (its readings come from its own seed) to `t_to_s` (or the
/// scene's end), evaluating the cycles in [t_from_s, t_to_s). Fails naming the option when
/// an option is out of its domain or a detector name is unknown, and when no tool has an
/// EM sensor.
[[nodiscard]] Result<DetectionExperiment> run_detection_experiment(sim::SimulatedWorld& world,
                                                                   const field::Calibration& calibration,
                                                                   const DetectionExperimentOptions& options);

}  // namespace hybridtrack::experiments
