#pragma once
/// What distortion detectors look at (paper 2.5): the EM sensors of one rigid body at one
/// instant, as corrected readings in one frame (the caller's: the optical frame after
/// field correction and registration, or the EM frame), with each sensor's distance from
/// the emitter for the noise model, and the optical pose of the body when the optical
/// tracker sees it.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <limits>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/core/tool_definition.hpp"
#include "hybridtrack/core/pose.hpp"

namespace hybridtrack::detection {

/// The known geometry of a rigid body carrying several EM sensors (the paper's plate: two
/// sensors 103 mm apart; a stylus with three).
struct RigidBody {
  std::string name;                                ///< tool name ("Plate")
  std::vector<std::string> sensors;                ///< sensor names, in the order readings come
  std::vector<Eigen::Vector3d> p_sensor_in_body_mm;  ///< each sensor's position in the body frame (mm)
  /// Each sensor's orientation in the body frame (R_body_sensor); empty when unknown.
  std::vector<Eigen::Quaterniond> q_body_sensor;
};

/// A tool's EM sensors as the rigid body the detectors check: the tool's name, its sensors'
/// names, positions and orientations in the tool frame (T_tool_sensor), in sensor order; no
/// orientations unless every sensor's is known.
[[nodiscard]] RigidBody rigid_body_of(const ToolDefinition& tool);

/// Checks that `body` gives one position per sensor name and at least one; the message
/// names the body and the counts. (Detectors add their own needs: finite positions, a
/// sensor count, a non-collinear layout.)
[[nodiscard]] Result<void> validate_position_count(const RigidBody& body);

/// One EM sensor reading of a snapshot. Default-constructed it is invalid.
struct SensorReading {
  bool valid = false;                                  ///< false: the device gave no usable pose
  Eigen::Vector3d p_mm = Eigen::Vector3d::Zero();      ///< sensor position in the snapshot frame (mm)
  bool has_orientation = false;                        ///< q is meaningful
  Eigen::Quaterniond q = Eigen::Quaterniond::Identity();  ///< R_frame_sensor
  double range_mm = std::numeric_limits<double>::quiet_NaN();  ///< distance from the emitter (mm)
  /// The device's own quality figure (Aurora's error value, the simulator's field-fit
  /// residual); NaN when the device gives none.
  double device_quality = std::numeric_limits<double>::quiet_NaN();

  /// Valid, with a finite position: what the position checks can use.
  [[nodiscard]] bool has_position() const { return valid && p_mm.allFinite(); }
};

/// The EM sensors of one body at one instant, plus the optical pose when available.
struct BodySnapshot {
  double t_s = 0.0;                        ///< measurement time (s)
  std::span<const SensorReading> sensors;  ///< one per body sensor, in `RigidBody::sensors` order
  /// T_frame_body from the optical tracker, in the snapshot frame, when it sees the body.
  std::optional<Pose> T_frame_body_optical;
  /// When the optical pose is older than `t_s` (a causal check takes the newest optical
  /// frame, from before this cycle): its time (s) and the body's sensors interpolated to it
  /// (one per sensor, same order). NaN and empty: the optical pose is at `t_s`.
  double t_optical_s = std::numeric_limits<double>::quiet_NaN();
  std::span<const SensorReading> sensors_at_optical{};
};

}  // namespace hybridtrack::detection
