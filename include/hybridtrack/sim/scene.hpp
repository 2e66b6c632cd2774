#pragma once
/// The simulated operating room: frames, devices, tools, distorters, occluders and their
/// trajectories, with a seed. Built from a scene file (`scene_file.hpp`) or in code.
///
/// Frames: `world` (the room), `opt` (the optical camera bar, fixed: T_world_opt), `em`
/// (the EM emitter, which sits under the table and moves only when the table tilts:
/// T_world_em(t)), and one frame per tool, distorter and occluder (T_world_x(t)).

#include <cstdint>
#include <optional>
#include <string>
#include <variant>
#include <vector>

#include <Eigen/Core>

#include "hybridtrack/core/pose.hpp"
#include "hybridtrack/sim/em_field.hpp"
#include "hybridtrack/sim/em_solver.hpp"
#include "hybridtrack/sim/occluders.hpp"
#include "hybridtrack/sim/optical_tracker.hpp"
#include "hybridtrack/sim/trajectory.hpp"

namespace hybridtrack::sim {

/// One EM sensor rigidly fixed on a tool.
struct EmSensorSpec {
  std::string name;     ///< unique in the scene, e.g. "stylus.s1"
  Pose T_tool_sensor;   ///< sensor frame into the tool frame (mm)
};

/// A tracked tool: optical LEDs (optional), EM sensors (zero or more), a tip, a path.
struct ToolSpec {
  std::string name;                        ///< unique, PLUS style ("Stylus", "Reference")
  std::optional<OpticalTool> optical;      ///< LED geometry; none: not seen by the OTS
  std::vector<EmSensorSpec> em_sensors;    ///< sensors on this tool
  Eigen::Vector3d p_tip_in_tool = Eigen::Vector3d::Zero();  ///< tool tip (mm)
  Trajectory T_world_tool;                 ///< where the tool is (its dwells are calibration points)
  /// Whether its slow free-hand motion gives calibration pairs (freehand.csv; default true).
  /// False for a tool nobody moves to calibrate, such as a patient reference that only
  /// breathes in place: its pairs would pile thousands of rows onto one spot of the field.
  bool freehand_pairs = true;
};

/// A ferromagnetic distorter, defined in its own frame (sphere centred at the origin, rod
/// along its x axis through the origin) and moved by its trajectory. A distorter that
/// never moves is static (e.g. the OR table); one that moves is dynamic (the steel rod).
struct DistorterSpec {
  std::string name;
  std::variant<InducedSphere, InducedRod> shape;  ///< in the distorter frame
  Trajectory T_world_distorter;
};

/// A line-of-sight blocker (hand, head, instrument), in its own frame, moved by its trajectory.
struct OccluderSpec {
  std::string name;
  Occluder shape;  ///< in the occluder frame
  Trajectory T_world_occluder;
};

/// The EM tracker (Flock of Birds class).
struct EmDeviceSpec {
  std::uint32_t device_id = 1;
  double rate_hz = 144.0;                      ///< measurement cycles per second (all sensors each cycle)
  Eigen::Vector3d coil_gain_error = Eigen::Vector3d::Zero();  ///< per-coil gain error (dimensionless)
  Eigen::Vector3d coil_tilt_rad = Eigen::Vector3d::Zero();    ///< coil non-orthogonality (rad)
  double position_noise_mm = 0.5;              ///< position jitter (RMS 3-D) at `noise_range_mm`
  double noise_range_mm = 305.0;               ///< range where the jitter is specified (mm)
  Hemisphere hemisphere = Hemisphere::Forward; ///< hemisphere the device reports in
  Eigen::Vector3d earth_field_world = Eigen::Vector3d::Zero();  ///< DC background (fu), world frame
  double max_range_mm = 760.0;                 ///< beyond this the device reports OutOfVolume
  double latency_s = 0.010;                    ///< host receive time minus true time (s)
  double clock_offset_s = 0.0;                 ///< device clock minus true time (s)

  // Imperfections of a real device (all off by default: a scene without them is simulated
  // exactly as before). None reaches the device's output except through its readings.

  /// Tail of the field noise: 0 Gaussian; nu > 2 a Student-t with nu degrees of freedom
  /// scaled to the same sigma (`add_field_noise`).
  double noise_tail_dof = 0.0;
  /// Interference bursts (e.g. electrocautery): a Poisson process of burst starts at this
  /// rate (per minute, >= 0; 0: none) over [0, duration_s], drawn from the scene seed.
  double burst_rate_per_min = 0.0;
  double burst_duration_s = 1.0;     ///< length of each burst (s, > 0); overlapping bursts merge
  double burst_noise_factor = 10.0;  ///< field-noise sigma multiplier during a burst (>= 1)
  /// Random extra delay of each cycle's host receive time, uniform in [0, latency_jitter_s)
  /// (s, >= 0; mean latency_jitter_s / 2), host times kept non-decreasing.
  double latency_jitter_s = 0.0;
  /// Slow drift of the coil gains (per hour, per coil): the gain error at true time t is
  /// coil_gain_error + gain_drift_per_hour * t / 3600 s.
  Eigen::Vector3d gain_drift_per_hour = Eigen::Vector3d::Zero();
};

/// A scripted moment worth marking in the outputs ("rod near sensors", "table tilt").
struct SceneEvent {
  double t_s = 0.0;
  std::string what;
};

/// The whole simulated world.
struct Scene {
  std::string name;
  std::uint64_t seed = 1;
  double duration_s = 10.0;
  Pose T_world_opt;                      ///< the camera bar (fixed)
  Trajectory T_world_em = Trajectory::constant(Pose{});  ///< the emitter (moves when the table tilts)
  EmDeviceSpec em;
  OpticalTrackerConfig optical;
  std::vector<ToolSpec> tools;
  std::vector<DistorterSpec> distorters;
  std::vector<OccluderSpec> occluders;
  std::vector<SceneEvent> events;
  /// When the user's calibration protocol ends (s from the start): what the person who ran
  /// it knows, and the start-up calibration's run. Unset: up to the room's first change,
  /// which only the simulator knows (scenes should state it).
  std::optional<double> calibration_until_s;
};

}  // namespace hybridtrack::sim
