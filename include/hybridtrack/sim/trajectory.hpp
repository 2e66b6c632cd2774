#pragma once
/// Time-parametrised poses for the simulated world: T_world_x(t) for tools, distorters,
/// occluders and the EM emitter. A trajectory is a sequence of contiguous segments (hold,
/// straight moves with slerp, grid visits with dwell, random-pose visits, smooth random
/// motion), built in order by `TrajectoryBuilder`, so every segment starts where the
/// previous one ended. Sampling never allocates and is deterministic.

#include <array>
#include <cstddef>
#include <cstdint>
#include <variant>
#include <vector>

#include <Eigen/Core>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/core/pose.hpp"

namespace hybridtrack::sim {

/// A pose at a time (s).
struct Keyframe {
  double t_s = 0.0;
  Pose pose;
};

/// Piecewise motion through keyframes (times strictly increasing): slerp + lerp between
/// neighbours, with a smoothstep in time so velocity is zero at each keyframe.
struct WaypointMotion {
  std::vector<Keyframe> keys;
};

/// Smooth random motion about `center` (world frame): each translation axis and each
/// component of a rotation vector is a sum of `kTerms` sinusoids with random periods in
/// [min_period_s, max_period_s] and phases, scaled so that |offset| <= amplitude_mm per
/// axis and the rotation angle <= amplitude_rad. Deterministic from its coefficients.
struct SmoothRandomMotion {
  static constexpr std::size_t kTerms = 4;
  Pose center;
  double t0_s = 0.0;  ///< time at which the phases are referenced
  std::array<std::array<double, kTerms>, 6> amplitude{};  ///< per DOF (mm for 0-2, rad for 3-5)
  std::array<std::array<double, kTerms>, 6> omega{};      ///< rad/s
  std::array<std::array<double, kTerms>, 6> phase{};      ///< rad
};

/// Surface tracing (digitising a skull or phantom surface): the tool origin follows a
/// spiral over a spherical cap, from the pole `center + radius * pole` out to the rim at
/// `cap_angle_rad` from it, in `turns` turns at constant parameter speed, over
/// [t0_s, t0_s + duration_s]; the tool rotation stays `rotation`.
struct SurfaceTraceMotion {
  Eigen::Vector3d center_mm = Eigen::Vector3d::Zero();  ///< sphere centre, world frame
  double radius_mm = 100.0;
  Eigen::Vector3d pole = Eigen::Vector3d::UnitZ();      ///< unit axis from the centre to the pole
  double cap_angle_rad = 0.5;
  double turns = 3.0;
  double t0_s = 0.0;
  double duration_s = 1.0;
  Eigen::Quaterniond rotation = Eigen::Quaterniond::Identity();
};

/// One segment of a trajectory, valid on [t_begin_s, t_end_s].
struct TrajectorySegment {
  double t_begin_s = 0.0;
  double t_end_s = 0.0;
  std::variant<Pose, WaypointMotion, SmoothRandomMotion, SurfaceTraceMotion> motion;  ///< Pose: a hold
};

/// An interval during which a trajectory holds still at a calibration point (e.g. the
/// stylus resting on a grid node): the simulator averages measurements over it.
struct Dwell {
  double t_begin_s = 0.0;
  double t_end_s = 0.0;
  std::size_t index = 0;  ///< node or pose number within its segment, from 0
};

/// T_world_x(t). Before the first segment it holds the first pose, after the last the
/// final pose.
class Trajectory {
 public:
  /// A trajectory that holds `pose` forever.
  static Trajectory constant(const Pose& pose);

  /// The pose at time `t_s` (no allocation; binary search over segments and keyframes).
  [[nodiscard]] Pose pose_at(double t_s) const;
  /// Time the last segment ends (s); 0 for a constant trajectory.
  [[nodiscard]] double end_time_s() const;
  [[nodiscard]] const std::vector<TrajectorySegment>& segments() const { return segments_; }
  /// Calibration dwells of all segments, in time order.
  [[nodiscard]] const std::vector<Dwell>& dwells() const { return dwells_; }

 private:
  friend class TrajectoryBuilder;
  std::vector<TrajectorySegment> segments_;
  std::vector<Dwell> dwells_;
};

/// Builds a trajectory segment by segment from a start pose and time. Every method
/// appends a segment that starts at the current pose and time and advances both;
/// methods that take durations fail with InvalidArgument on a non-positive or
/// non-finite duration (naming it).
class TrajectoryBuilder {
 public:
  explicit TrajectoryBuilder(const Pose& start, double t_start_s = 0.0);

  /// Stays at the current pose for `duration_s`.
  Result<void> hold(double duration_s);
  /// Moves to `target` in `duration_s` (smoothstep slerp + lerp).
  Result<void> move_to(const Pose& target, double duration_s);
  /// Visits the nodes of a grid: `counts` nodes along x, y, z of `T_world_grid` (the
  /// first node at its origin), `spacing_mm` apart, in boustrophedon order, keeping the
  /// rotation of `T_world_grid` composed with `tool_rotation`. Each node: move for
  /// `move_s`, then dwell `dwell_s` (recorded as a `Dwell`). The paper's calibration run is
  /// counts 5 x 5 x 5, spacing 50 mm.
  Result<void> grid_visit(const Pose& T_world_grid, const std::array<int, 3>& counts, double spacing_mm,
                          const Eigen::Quaterniond& tool_rotation, double move_s, double dwell_s);
  /// Visits `count` random poses drawn uniformly in the box `center` +- `half_extent_mm`
  /// (world axes) with rotations up to `max_angle_rad` from `center`'s rotation about a
  /// random axis; move `move_s`, dwell `dwell_s` each (recorded as dwells).
  Result<void> random_poses(const Pose& center, const Eigen::Vector3d& half_extent_mm, double max_angle_rad,
                            int count, double move_s, double dwell_s, std::uint64_t seed);
  /// Smooth random motion about the current pose for `duration_s`; ends where it starts
  /// a continuous path back (a final `move_to` of the current pose is appended over
  /// `return_s`).
  Result<void> smooth_random(double duration_s, const Eigen::Vector3d& amplitude_mm, double amplitude_rad,
                             double min_period_s, double max_period_s, std::uint64_t seed, double return_s = 1.0);

  /// Traces a spherical cap (see `SurfaceTraceMotion`): moves to the pole over `move_s`,
  /// then spirals out to the rim in `duration_s`, keeping the current rotation. `pole` is
  /// normalised (non-zero); radius > 0, cap angle in (0, pi], turns > 0.
  Result<void> surface_trace(const Eigen::Vector3d& center_mm, double radius_mm, const Eigen::Vector3d& pole,
                             double cap_angle_rad, double turns, double duration_s, double move_s);

  /// The current pose and time (where the next segment will start).
  [[nodiscard]] const Pose& pose() const { return pose_; }
  [[nodiscard]] double time_s() const { return t_; }

  /// The trajectory built so far.
  [[nodiscard]] Trajectory build() const;

 private:
  /// Appends one waypoint segment visiting `poses` in order: a move of `move_s` to each,
  /// then a dwell of `dwell_s` there (recorded as a `Dwell` numbered by visit order).
  void append_visits(const std::vector<Pose>& poses, double move_s, double dwell_s);

  Trajectory trajectory_;
  Pose pose_;
  double t_;
};

}  // namespace hybridtrack::sim
