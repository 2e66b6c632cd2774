#pragma once
/// The simulated world at run time: evaluates a `Scene` at any time and produces what the
/// devices would report, with the ground truth beside it. The EM device runs DC cycles at
/// its rate (every sensor each cycle); the optical device strobes the LEDs of all tools in
/// turn, so its frame period is set by the total LED count.
///
/// The EM device computes each sensor pose from the measured 3x3 coupling matrix with the
/// IDEAL dipole model (`solve_pose`), so coil errors, ferromagnetic distorters and noise
/// reach position and orientation the way they do on a real device. It does not know
/// about distortion: its status only says whether the solve converged and whether the
/// sensor is within range.

#include <cstddef>
#include <limits>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/core/sample.hpp"
#include "hybridtrack/sim/scene.hpp"

namespace hybridtrack::sim {

/// Nominal accuracy of the EM device without ferromagnetic material (mm, RMS), the Flock of
/// Birds figure; part of the error estimate the device reports.
inline constexpr double kEmNominalAccuracyMm = 1.8;

/// What the EM device reports for one sensor in one cycle, plus the truth.
struct EmReading {
  double t_true_s = 0.0;
  std::size_t sensor_index = 0;     ///< index into `SimulatedWorld::em_sensors()`
  /// Device output: pose T_em_sensor as solved (mm), status Ok / OutOfVolume / Invalid,
  /// times, error estimate (nominal accuracy and range-dependent jitter, mm), and the
  /// field-fit residual as `device_quality` (relative).
  Sample sample;
  Eigen::Matrix3d coupling = Eigen::Matrix3d::Zero();  ///< measured (noisy) coupling matrix (fu)
  Pose T_em_sensor_true;            ///< ground truth, EM frame
};

/// What the optical device reports for one tool in one frame, plus the truth.
struct OpticalReading {
  double t_true_s = 0.0;
  std::size_t tool_index = 0;       ///< index into `Scene::tools`
  OpticalMeasurement measurement;   ///< sample (T_opt_tool, status Ok/Missing), visible LEDs, FRE
  Pose T_opt_tool_true;             ///< ground truth, optical frame
};

/// An interval of EM interference (`EmDeviceSpec::burst_rate_per_min`): the field-noise sigma
/// is `burst_noise_factor` times its own on [t_begin_s, t_end_s) (true time, s).
struct NoiseBurst {
  double t_begin_s = 0.0;
  double t_end_s = 0.0;
};

/// A sensor of the scene with its tool, flattened for indexing.
struct EmSensorRef {
  std::size_t tool_index = 0;
  std::size_t sensor_in_tool = 0;
  std::string name;
};

/// The running simulation. Not thread-safe; all randomness comes from generators seeded
/// from the scene's seed, so the same scene and seed give the same readings everywhere.
/// Each imperfection of the devices (scene.hpp) draws from a generator of its own, so
/// turning one on leaves the draws of the others, and of a scene without it, unchanged.
class SimulatedWorld {
 public:
  /// Validates the scene (physical parameters, trajectories, the EM device's imperfections:
  /// noise_tail_dof 0 or > 2, burst rate >= 0, burst duration > 0, burst factor >= 1, jitter
  /// >= 0, every coil gain 1 + error + drift positive over [0, duration_s]; InvalidArgument
  /// naming the value), draws the interference bursts and prepares buffers.
  [[nodiscard]] static Result<SimulatedWorld> create(Scene scene);

  [[nodiscard]] const Scene& scene() const { return scene_; }
  [[nodiscard]] const std::vector<EmSensorRef>& em_sensors() const { return sensors_; }
  /// Indices of the tools with LEDs (seen by the optical tracker).
  [[nodiscard]] const std::vector<std::size_t>& optical_tools() const { return optical_tools_; }

  /// Time between EM cycles (s).
  [[nodiscard]] double em_period_s() const { return 1.0 / scene_.em.rate_hz; }
  /// Time between optical frames (s): all LEDs of all tools fired in turn.
  [[nodiscard]] double optical_period_s() const { return optical_period_s_; }

  /// One EM cycle at true time `t_s`: one reading per sensor, written into `out` (resized
  /// to the sensor count; no allocation once its capacity suffices). All readings of a
  /// cycle share one host time, t_s + latency_s + a jitter draw; over cycles called in
  /// increasing `t_s` the host times never decrease (a later cycle is received no earlier
  /// than the one before; calling with an earlier `t_s` starts over).
  void em_cycle(double t_s, std::vector<EmReading>& out);
  /// One optical frame at true time `t_s`: one reading per optical tool into `out`, sharing
  /// one host time as `em_cycle`'s do (`OpticalTracker::draw_host_delay_s`).
  void optical_frame(double t_s, std::vector<OpticalReading>& out);

  /// Ground truth at time `t_s`.
  [[nodiscard]] Pose T_world_em(double t_s) const { return scene_.T_world_em.pose_at(t_s); }
  [[nodiscard]] Pose T_opt_em(double t_s) const { return scene_.T_world_opt.inverse() * T_world_em(t_s); }
  [[nodiscard]] Pose T_world_tool(std::size_t tool, double t_s) const {
    return scene_.tools[tool].T_world_tool.pose_at(t_s);
  }
  [[nodiscard]] Pose T_em_sensor(std::size_t sensor, double t_s) const;
  /// The EM environment (distorters in the EM frame) at `t_s`, as the last cycle used it.
  [[nodiscard]] const EmEnvironment& environment() const { return environment_; }
  /// The emitter (its coil matrix with the drifted gains) as the last cycle used it.
  [[nodiscard]] const EmEmitter& emitter() const { return emitter_; }
  /// Updates `environment()` and the emitter's drifting coil gains to time `t_s` (done by
  /// `em_cycle`; exposed for analysis).
  void update_environment(double t_s);

  /// Truth for analysis: the pose the EM device would report for a sensor at
  /// `T_em_sensor_true` in the current `environment()` and `emitter()` without measurement
  /// noise, i.e. the true pose plus the systematic error of the coil errors (drift included)
  /// and the distorters (EM frame, mm). Empty when the device could not form a pose there.
  /// Deterministic; does not touch the noise generators.
  [[nodiscard]] std::optional<Pose> noise_free_reading(const Pose& T_em_sensor_true) const;

  /// Truth for analysis: the EM interference bursts over [0, duration_s], sorted and
  /// disjoint (overlapping bursts merged). Empty without bursts.
  [[nodiscard]] const std::vector<NoiseBurst>& em_noise_bursts() const { return bursts_; }
  /// Truth for analysis: the factor on the EM field-noise sigma at true time `t_s`:
  /// `burst_noise_factor` inside a burst, else 1. No allocation (binary search).
  [[nodiscard]] double em_noise_factor(double t_s) const;

 private:
  SimulatedWorld(Scene scene, OpticalTracker optical);
  /// T_em_sensor at `t_s` given the emitter pose at that time (computed once per cycle).
  [[nodiscard]] Pose sensor_pose(std::size_t sensor, const Pose& T_em_world, double t_s) const;
  /// `update_environment` given the emitter pose at `t_s`.
  void update_environment(double t_s, const Pose& T_em_world);

  /// Host receive times of one device, kept non-decreasing while true time increases.
  struct HostClock {
    double last_t_s = -std::numeric_limits<double>::infinity();
    double last_host_s = -std::numeric_limits<double>::infinity();
    /// The host time of a frame taken at `t_s` that would arrive at `host_s`.
    double stamp(double t_s, double host_s);
  };

  Scene scene_;
  OpticalTracker optical_;
  EmEmitter emitter_;
  Eigen::Matrix3d coil_directions_ = Eigen::Matrix3d::Identity();  ///< unit coil directions
  bool gains_drift_ = false;
  std::vector<NoiseBurst> bursts_;
  HostClock em_clock_;
  HostClock optical_clock_;
  EmSolverOptions solver_;
  double field_sigma_fu_ = 0.0;
  double optical_period_s_ = 0.0;
  std::vector<EmSensorRef> sensors_;
  std::vector<std::size_t> optical_tools_;
  EmEnvironment environment_;
  std::vector<Occluder> occluders_opt_;
  std::mt19937_64 em_rng_;
  std::mt19937_64 optical_rng_;
  std::mt19937_64 em_timing_rng_;       ///< EM latency jitter
  std::mt19937_64 optical_timing_rng_;  ///< optical latency jitter
};

}  // namespace hybridtrack::sim
