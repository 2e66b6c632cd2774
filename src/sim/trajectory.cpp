#include "hybridtrack/sim/trajectory.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cassert>
#include <cmath>
#include <numbers>
#include <random>
#include <string_view>
#include <utility>

namespace hybridtrack::sim {
namespace {

/// The value of a `Result<Pose>` that cannot fail for finite input (asserted).
Pose unwrap(const Result<Pose>& r) {
  assert(r.has_value());
  return *r;
}

/// Smoothstep 3s^2 - 2s^3: zero velocity at s = 0 and s = 1.
double smoothstep(double s) {
  return s * s * (3.0 - 2.0 * s);
}

bool same_pose(const Pose& a, const Pose& b) {
  return a.translation() == b.translation() && a.rotation().coeffs() == b.rotation().coeffs();
}

/// Pose of a waypoint motion at `t_s`, clamped to its first and last keys. No allocation.
Pose evaluate(const WaypointMotion& m, double t_s) {
  const std::vector<Keyframe>& keys = m.keys;
  assert(!keys.empty());
  if (keys.size() == 1 || !(t_s > keys.front().t_s)) return keys.front().pose;
  if (t_s >= keys.back().t_s) return keys.back().pose;
  // First key strictly after t_s; t_s is inside (keys.front, keys.back), so 1 <= k1 < size.
  const auto it =
      std::upper_bound(keys.begin(), keys.end(), t_s, [](double t, const Keyframe& key) { return t < key.t_s; });
  const Keyframe& k1 = *it;
  const Keyframe& k0 = *(it - 1);
  if (same_pose(k0.pose, k1.pose)) return k0.pose;  // a dwell holds the node exactly
  const double s = std::clamp((t_s - k0.t_s) / (k1.t_s - k0.t_s), 0.0, 1.0);
  return interpolate(k0.pose, k1.pose, smoothstep(s));
}

/// Pose of a smooth random motion at `t_s`: center translated by the world-frame offset
/// and rotated (in its own frame) by exp of the rotation-vector offset. No allocation.
Pose evaluate(const SmoothRandomMotion& m, double t_s) {
  const double dt = t_s - m.t0_s;
  std::array<double, 6> offset{};
  for (std::size_t d = 0; d < 6; ++d) {
    for (std::size_t i = 0; i < SmoothRandomMotion::kTerms; ++i) {
      offset[d] += m.amplitude[d][i] * (std::sin(m.omega[d][i] * dt + m.phase[d][i]) - std::sin(m.phase[d][i]));
    }
  }
  const Eigen::Vector3d dp_world(offset[0], offset[1], offset[2]);
  const Eigen::Vector3d rotvec(offset[3], offset[4], offset[5]);
  const Pose R_center_x = unwrap(Pose::from_rotation_vector(rotvec, Eigen::Vector3d::Zero()));
  return unwrap(Pose::from_quaternion(m.center.rotation() * R_center_x.rotation(), m.center.translation() + dp_world));
}

/// Point of a surface trace at `t_s` (clamped to its duration). No allocation.
Pose evaluate(const SurfaceTraceMotion& m, double t_s) {
  const double s = std::clamp((t_s - m.t0_s) / m.duration_s, 0.0, 1.0);
  const Eigen::Vector3d e1 = m.pole.unitOrthogonal();
  const Eigen::Vector3d e2 = m.pole.cross(e1);
  const double theta = s * m.cap_angle_rad;
  const double phi = 2.0 * std::numbers::pi * m.turns * s;
  const Eigen::Vector3d p = m.center_mm + m.radius_mm * (std::sin(theta) * (std::cos(phi) * e1 + std::sin(phi) * e2) +
                                                         std::cos(theta) * m.pole);
  return unwrap(Pose::from_quaternion(m.rotation, p));
}

Pose evaluate(const Pose& hold, double /*t_s*/) {
  return hold;
}

Pose evaluate(const TrajectorySegment& segment, double t_s) {
  return std::visit([t_s](const auto& motion) { return evaluate(motion, t_s); }, segment.motion);
}

/// Fails unless `value` is finite and > 0: "<fn>: <name> = <value> must be > 0".
Result<void> check_positive(std::string_view fn, std::string_view name, double value) {
  if (std::isfinite(value) && value > 0.0) return {};
  return fail(ErrorCode::InvalidArgument, fmt::format("{}: {} = {} must be > 0", fn, name, value));
}

/// Fails unless `value` is finite and >= 0.
Result<void> check_non_negative(std::string_view fn, std::string_view name, double value) {
  if (std::isfinite(value) && value >= 0.0) return {};
  return fail(ErrorCode::InvalidArgument, fmt::format("{}: {} = {} must be >= 0", fn, name, value));
}

Result<void> check_non_negative(std::string_view fn, std::string_view name, const Eigen::Vector3d& v) {
  for (int k = 0; k < 3; ++k) {
    if (!(std::isfinite(v(k)) && v(k) >= 0.0)) {
      return fail(ErrorCode::InvalidArgument, fmt::format("{}: {}[{}] = {} must be >= 0", fn, name, k, v(k)));
    }
  }
  return {};
}

/// Largest number of nodes or poses one call may add.
constexpr std::size_t kMaxVisits = 1'000'000;

}  // namespace

// ---------------------------------------------------------------------------------------
// Trajectory

Trajectory Trajectory::constant(const Pose& pose) {
  Trajectory trajectory;
  trajectory.segments_.push_back(TrajectorySegment{0.0, 0.0, pose});
  return trajectory;
}

Pose Trajectory::pose_at(double t_s) const {
  if (segments_.empty()) return Pose::identity();
  const TrajectorySegment& first = segments_.front();
  const TrajectorySegment& last = segments_.back();
  // NaN and times before the start hold the first pose.
  if (!(t_s >= first.t_begin_s)) return evaluate(first, first.t_begin_s);
  if (t_s >= last.t_end_s) return evaluate(last, last.t_end_s);
  // Last segment with t_begin <= t_s (at a boundary: the later one, which starts where the
  // earlier one ends).
  const auto it = std::upper_bound(segments_.begin(), segments_.end(), t_s,
                                   [](double t, const TrajectorySegment& s) { return t < s.t_begin_s; });
  const TrajectorySegment& segment = *(it - 1);
  return evaluate(segment, std::min(t_s, segment.t_end_s));
}

double Trajectory::end_time_s() const {
  return segments_.empty() ? 0.0 : segments_.back().t_end_s;
}

// ---------------------------------------------------------------------------------------
// TrajectoryBuilder

TrajectoryBuilder::TrajectoryBuilder(const Pose& start, double t_start_s) : pose_(start), t_(t_start_s) {
  assert(std::isfinite(t_start_s));
}

Result<void> TrajectoryBuilder::hold(double duration_s) {
  if (auto ok = check_positive("hold", "duration_s", duration_s); !ok) return ok;
  trajectory_.segments_.push_back(TrajectorySegment{t_, t_ + duration_s, pose_});
  t_ += duration_s;
  return {};
}

Result<void> TrajectoryBuilder::move_to(const Pose& target, double duration_s) {
  if (auto ok = check_positive("move_to", "duration_s", duration_s); !ok) return ok;
  WaypointMotion motion;
  motion.keys = {Keyframe{t_, pose_}, Keyframe{t_ + duration_s, target}};
  trajectory_.segments_.push_back(TrajectorySegment{t_, t_ + duration_s, std::move(motion)});
  t_ += duration_s;
  pose_ = target;
  return {};
}

Result<void> TrajectoryBuilder::grid_visit(const Pose& T_world_grid, const std::array<int, 3>& counts,
                                           double spacing_mm, const Eigen::Quaterniond& tool_rotation, double move_s,
                                           double dwell_s) {
  constexpr std::string_view fn = "grid_visit";
  for (std::size_t a = 0; a < 3; ++a) {
    if (counts[a] < 1) {
      return fail(ErrorCode::InvalidArgument, fmt::format("{}: counts[{}] = {} must be >= 1", fn, a, counts[a]));
    }
  }
  const std::size_t nx = static_cast<std::size_t>(counts[0]);
  const std::size_t ny = static_cast<std::size_t>(counts[1]);
  const std::size_t nz = static_cast<std::size_t>(counts[2]);
  if (static_cast<double>(nx) * static_cast<double>(ny) * static_cast<double>(nz) > static_cast<double>(kMaxVisits)) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("{}: counts = {} x {} x {} exceed {} nodes", fn, nx, ny, nz, kMaxVisits));
  }
  if (auto ok = check_positive(fn, "spacing_mm", spacing_mm); !ok) return ok;
  if (auto ok = check_positive(fn, "move_s", move_s); !ok) return ok;
  if (auto ok = check_positive(fn, "dwell_s", dwell_s); !ok) return ok;
  const Result<Pose> tool = Pose::from_quaternion(tool_rotation, Eigen::Vector3d::Zero());
  if (!tool) return std::unexpected(tool.error().with_context("grid_visit: tool_rotation"));
  const Eigen::Quaterniond q_world_tool = T_world_grid.rotation() * tool->rotation();

  std::vector<Pose> nodes;
  nodes.reserve(nx * ny * nz);
  std::size_t row = 0;  // rows along x visited so far: alternate direction each row
  for (std::size_t k = 0; k < nz; ++k) {
    for (std::size_t jj = 0; jj < ny; ++jj, ++row) {
      const std::size_t j = (k % 2 == 0) ? jj : ny - 1 - jj;
      for (std::size_t ii = 0; ii < nx; ++ii) {
        const std::size_t i = (row % 2 == 0) ? ii : nx - 1 - ii;
        const Eigen::Vector3d p_in_grid(static_cast<double>(i) * spacing_mm, static_cast<double>(j) * spacing_mm,
                                        static_cast<double>(k) * spacing_mm);
        nodes.push_back(unwrap(Pose::from_quaternion(q_world_tool, T_world_grid * p_in_grid)));
      }
    }
  }
  append_visits(nodes, move_s, dwell_s);
  return {};
}

Result<void> TrajectoryBuilder::random_poses(const Pose& center, const Eigen::Vector3d& half_extent_mm,
                                             double max_angle_rad, int count, double move_s, double dwell_s,
                                             std::uint64_t seed) {
  constexpr std::string_view fn = "random_poses";
  if (auto ok = check_non_negative(fn, "half_extent_mm", half_extent_mm); !ok) return ok;
  if (!(std::isfinite(max_angle_rad) && max_angle_rad >= 0.0 && max_angle_rad <= std::numbers::pi)) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("{}: max_angle_rad = {} must be in [0, pi]", fn, max_angle_rad));
  }
  if (count < 1 || static_cast<std::size_t>(count) > kMaxVisits) {
    return fail(ErrorCode::InvalidArgument, fmt::format("{}: count = {} must be in [1, {}]", fn, count, kMaxVisits));
  }
  if (auto ok = check_positive(fn, "move_s", move_s); !ok) return ok;
  if (auto ok = check_positive(fn, "dwell_s", dwell_s); !ok) return ok;

  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  std::normal_distribution<double> gauss(0.0, 1.0);
  const std::size_t n = static_cast<std::size_t>(count);
  std::vector<Pose> poses;
  poses.reserve(n);
  for (std::size_t m = 0; m < n; ++m) {
    Eigen::Vector3d offset_mm;
    for (int a = 0; a < 3; ++a) offset_mm(a) = (2.0 * unit(rng) - 1.0) * half_extent_mm(a);
    Eigen::Vector3d axis;
    do {
      axis = Eigen::Vector3d(gauss(rng), gauss(rng), gauss(rng));
    } while (axis.norm() < 1e-6);
    axis.normalize();
    const double angle = unit(rng) * max_angle_rad;
    const Pose R_center_pose = unwrap(Pose::from_rotation_vector(angle * axis, Eigen::Vector3d::Zero()));
    poses.push_back(
        unwrap(Pose::from_quaternion(center.rotation() * R_center_pose.rotation(), center.translation() + offset_mm)));
  }
  append_visits(poses, move_s, dwell_s);
  return {};
}

Result<void> TrajectoryBuilder::surface_trace(const Eigen::Vector3d& center_mm, double radius_mm,
                                              const Eigen::Vector3d& pole, double cap_angle_rad, double turns,
                                              double duration_s, double move_s) {
  constexpr std::string_view fn = "surface_trace";
  if (!center_mm.allFinite()) return fail(ErrorCode::InvalidArgument, fmt::format("{}: center_mm is not finite", fn));
  if (auto ok = check_positive(fn, "radius_mm", radius_mm); !ok) return ok;
  if (!pole.allFinite() || pole.norm() < 1e-9) {
    return fail(ErrorCode::InvalidArgument, fmt::format("{}: pole must be a finite non-zero vector", fn));
  }
  if (!(std::isfinite(cap_angle_rad) && cap_angle_rad > 0.0 && cap_angle_rad <= std::numbers::pi)) {
    return fail(ErrorCode::InvalidArgument, fmt::format("{}: cap_angle_rad = {} must be in (0, pi]", fn, cap_angle_rad));
  }
  if (auto ok = check_positive(fn, "turns", turns); !ok) return ok;
  if (auto ok = check_positive(fn, "duration_s", duration_s); !ok) return ok;
  if (auto ok = check_positive(fn, "move_s", move_s); !ok) return ok;
  SurfaceTraceMotion trace{center_mm, radius_mm, pole.normalized(), cap_angle_rad, turns, t_ + move_s, duration_s,
                           pose_.rotation()};
  if (auto moved = move_to(evaluate(trace, trace.t0_s), move_s); !moved) return moved;
  const Pose end = evaluate(trace, trace.t0_s + duration_s);
  trajectory_.segments_.push_back(TrajectorySegment{t_, t_ + duration_s, trace});
  t_ += duration_s;
  pose_ = end;
  return {};
}

void TrajectoryBuilder::append_visits(const std::vector<Pose>& poses, double move_s, double dwell_s) {
  WaypointMotion motion;
  motion.keys.reserve(1 + 2 * poses.size());
  motion.keys.push_back(Keyframe{t_, pose_});
  double t = t_;
  for (std::size_t m = 0; m < poses.size(); ++m) {
    const double t_arrive = t + move_s;
    const double t_leave = t_arrive + dwell_s;
    motion.keys.push_back(Keyframe{t_arrive, poses[m]});
    motion.keys.push_back(Keyframe{t_leave, poses[m]});
    trajectory_.dwells_.push_back(Dwell{t_arrive, t_leave, m});
    t = t_leave;
  }
  pose_ = motion.keys.back().pose;
  trajectory_.segments_.push_back(TrajectorySegment{t_, t, std::move(motion)});
  t_ = t;
}

Result<void> TrajectoryBuilder::smooth_random(double duration_s, const Eigen::Vector3d& amplitude_mm,
                                              double amplitude_rad, double min_period_s, double max_period_s,
                                              std::uint64_t seed, double return_s) {
  constexpr std::string_view fn = "smooth_random";
  if (auto ok = check_positive(fn, "duration_s", duration_s); !ok) return ok;
  if (auto ok = check_non_negative(fn, "amplitude_mm", amplitude_mm); !ok) return ok;
  if (auto ok = check_non_negative(fn, "amplitude_rad", amplitude_rad); !ok) return ok;
  if (auto ok = check_positive(fn, "min_period_s", min_period_s); !ok) return ok;
  if (!(std::isfinite(max_period_s) && max_period_s >= min_period_s)) {
    return fail(ErrorCode::InvalidArgument, fmt::format("{}: max_period_s = {} must be finite and >= min_period_s = {}",
                                                        fn, max_period_s, min_period_s));
  }
  if (auto ok = check_positive(fn, "return_s", return_s); !ok) return ok;

  // Each term a_i (sin(w t + phi) - sin(phi)) lies in [-2 a_i, 2 a_i], so sum_i 2 a_i = bound
  // keeps the DOF within its bound. A rotation vector with every component within b has
  // norm (= angle) at most sqrt(3) b.
  std::array<double, 6> bound{};
  for (std::size_t d = 0; d < 3; ++d) bound[d] = amplitude_mm(static_cast<int>(d));
  for (std::size_t d = 3; d < 6; ++d) bound[d] = amplitude_rad / std::numbers::sqrt3;

  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  SmoothRandomMotion motion;
  motion.center = pose_;
  motion.t0_s = t_;
  for (std::size_t d = 0; d < 6; ++d) {
    std::array<double, SmoothRandomMotion::kTerms> weight{};
    double weight_sum = 0.0;
    for (std::size_t i = 0; i < SmoothRandomMotion::kTerms; ++i) {
      const double period_s = min_period_s + unit(rng) * (max_period_s - min_period_s);
      motion.omega[d][i] = 2.0 * std::numbers::pi / period_s;
      motion.phase[d][i] = 2.0 * std::numbers::pi * unit(rng);
      weight[i] = 0.5 + 0.5 * unit(rng);
      weight_sum += weight[i];
    }
    for (std::size_t i = 0; i < SmoothRandomMotion::kTerms; ++i) {
      motion.amplitude[d][i] = bound[d] * weight[i] / (2.0 * weight_sum);
    }
  }
  const Pose start = pose_;
  const double t_end = t_ + duration_s;
  pose_ = evaluate(motion, t_end);
  trajectory_.segments_.push_back(TrajectorySegment{t_, t_end, motion});
  t_ = t_end;
  return move_to(start, return_s);  // validated above: cannot fail
}

Trajectory TrajectoryBuilder::build() const {
  if (!trajectory_.segments_.empty()) return trajectory_;
  // Nothing appended yet: hold the start pose forever.
  Trajectory trajectory;
  trajectory.segments_.push_back(TrajectorySegment{t_, t_, pose_});
  return trajectory;
}

}  // namespace hybridtrack::sim
