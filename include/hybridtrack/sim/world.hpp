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

/// A sensor of the scene with its tool, flattened for indexing.
struct EmSensorRef {
  std::size_t tool_index = 0;
  std::size_t sensor_in_tool = 0;
  std::string name;
};

/// The running simulation. Not thread-safe; all randomness comes from generators seeded
/// from the scene's seed, so the same scene and seed give the same readings everywhere.
class SimulatedWorld {
 public:
  /// Validates the scene (physical parameters, trajectories) and prepares buffers.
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
  /// to the sensor count; no allocation once its capacity suffices).
  void em_cycle(double t_s, std::vector<EmReading>& out);
  /// One optical frame at true time `t_s`: one reading per optical tool into `out`.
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
  /// Updates `environment()` to time `t_s` (done by `em_cycle`; exposed for analysis).
  void update_environment(double t_s);

  /// Truth for analysis: the pose the EM device would report for a sensor at
  /// `T_em_sensor_true` in the current `environment()` without measurement noise, i.e. the
  /// true pose plus the systematic error of the coil errors and the distorters (EM frame,
  /// mm). Empty when the device could not form a pose there. Deterministic; does not touch
  /// the noise generators.
  [[nodiscard]] std::optional<Pose> noise_free_reading(const Pose& T_em_sensor_true) const;

 private:
  SimulatedWorld(Scene scene, OpticalTracker optical);
  /// T_em_sensor at `t_s` given the emitter pose at that time (computed once per cycle).
  [[nodiscard]] Pose sensor_pose(std::size_t sensor, const Pose& T_em_world, double t_s) const;
  /// `update_environment` given the emitter pose at `t_s`.
  void update_environment(double t_s, const Pose& T_em_world);

  Scene scene_;
  OpticalTracker optical_;
  EmEmitter emitter_;
  EmSolverOptions solver_;
  double field_sigma_fu_ = 0.0;
  double optical_period_s_ = 0.0;
  std::vector<EmSensorRef> sensors_;
  std::vector<std::size_t> optical_tools_;
  EmEnvironment environment_;
  std::vector<Occluder> occluders_opt_;
  std::mt19937_64 em_rng_;
  std::mt19937_64 optical_rng_;
};

}  // namespace hybridtrack::sim
