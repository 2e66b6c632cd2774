#include "hybridtrack/sim/trajectory.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>
#include <numbers>
#include <random>
#include <set>
#include <string>
#include <tuple>
#include <vector>

namespace hybridtrack::sim {
namespace {

Pose make_pose(const Eigen::Vector3d& rotvec, const Eigen::Vector3d& t) {
  return *Pose::from_rotation_vector(rotvec, t);
}

const Pose kStart = make_pose(Eigen::Vector3d(0.1, -0.2, 0.3), Eigen::Vector3d(10, 20, -300));
const Pose kTarget = make_pose(Eigen::Vector3d(-0.4, 0.5, 0.1), Eigen::Vector3d(110, -80, -200));

double pose_gap(const Pose& a, const Pose& b) {
  return std::max(translation_distance_mm(a, b), rotation_distance_rad(a, b));
}

void expect_same_pose(const Pose& a, const Pose& b, double tol, const std::string& where = "") {
  EXPECT_LT(translation_distance_mm(a, b), tol) << where;
  EXPECT_LT(rotation_distance_rad(a, b), tol) << where;
}

void expect_identical(const Pose& a, const Pose& b, const std::string& where = "") {
  EXPECT_EQ(a.translation(), b.translation()) << where;
  EXPECT_EQ(a.rotation().coeffs(), b.rotation().coeffs()) << where;
}

/// A trajectory that uses every builder method.
Trajectory every_method() {
  TrajectoryBuilder b(kStart, 2.0);
  EXPECT_TRUE(b.hold(0.5));
  EXPECT_TRUE(b.move_to(kTarget, 1.5));
  const Pose T_world_grid = make_pose(Eigen::Vector3d(0.0, 0.0, 0.7), Eigen::Vector3d(-50, 30, -250));
  EXPECT_TRUE(b.grid_visit(T_world_grid, {2, 3, 2}, 40.0,
                           Eigen::Quaterniond(Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitX())), 0.8, 0.4));
  EXPECT_TRUE(b.random_poses(kTarget, Eigen::Vector3d(30, 20, 10), 0.5, 6, 0.7, 0.3, 99));
  EXPECT_TRUE(b.smooth_random(5.0, Eigen::Vector3d(15, 10, 5), 0.2, 0.5, 3.0, 7, 1.2));
  EXPECT_TRUE(b.hold(1.0));
  return b.build();
}

// ---- A linear-scan reference for pose_at, written from the header's spec. ----

Pose reference_motion(const Pose& hold, double) {
  return hold;
}

Pose reference_motion(const WaypointMotion& m, double t) {
  if (t <= m.keys.front().t_s) return m.keys.front().pose;
  for (std::size_t k = 0; k + 1 < m.keys.size(); ++k) {
    const Keyframe& a = m.keys[k];
    const Keyframe& b = m.keys[k + 1];
    if (t >= a.t_s && t < b.t_s) {
      const double s = (t - a.t_s) / (b.t_s - a.t_s);
      return interpolate(a.pose, b.pose, s * s * (3.0 - 2.0 * s));
    }
  }
  return m.keys.back().pose;
}

Pose reference_motion(const SurfaceTraceMotion& m, double t) {
  // Spherical coordinates about the pole, written independently of the implementation.
  const double s = std::min(1.0, std::max(0.0, (t - m.t0_s) / m.duration_s));
  const Eigen::Vector3d a = m.pole.unitOrthogonal();
  const Eigen::Vector3d b = m.pole.cross(a);
  const double polar = s * m.cap_angle_rad;
  const double azimuth = 2.0 * 3.141592653589793 * m.turns * s;
  const Eigen::Vector3d dir = std::cos(polar) * m.pole + std::sin(polar) * (std::cos(azimuth) * a + std::sin(azimuth) * b);
  return *Pose::from_quaternion(m.rotation, m.center_mm + m.radius_mm * dir);
}

Pose reference_motion(const SmoothRandomMotion& m, double t) {
  Eigen::Matrix<double, 6, 1> off = Eigen::Matrix<double, 6, 1>::Zero();
  for (int d = 0; d < 6; ++d) {
    for (std::size_t i = 0; i < SmoothRandomMotion::kTerms; ++i) {
      const auto dd = static_cast<std::size_t>(d);
      off(d) +=
          m.amplitude[dd][i] * (std::sin(m.omega[dd][i] * (t - m.t0_s) + m.phase[dd][i]) - std::sin(m.phase[dd][i]));
    }
  }
  const Eigen::Quaterniond q = m.center.rotation() * make_pose(off.tail<3>(), Eigen::Vector3d::Zero()).rotation();
  return *Pose::from_quaternion(q, m.center.translation() + off.head<3>());
}

Pose reference_pose_at(const Trajectory& traj, double t) {
  const auto& segs = traj.segments();
  const TrajectorySegment* chosen = &segs.front();
  double t_eval = segs.front().t_begin_s;
  if (t >= segs.back().t_end_s) {
    chosen = &segs.back();
    t_eval = segs.back().t_end_s;
  } else {
    for (const TrajectorySegment& s : segs) {
      if (s.t_begin_s <= t) {
        chosen = &s;
        t_eval = t;
      }
    }
  }
  return std::visit([t_eval](const auto& m) { return reference_motion(m, t_eval); }, chosen->motion);
}

// ---- Tests ----

TEST(Trajectory, ConstantHoldsItsPoseAtAllTimes) {
  const Trajectory traj = Trajectory::constant(kStart);
  EXPECT_EQ(traj.end_time_s(), 0.0);
  EXPECT_TRUE(traj.dwells().empty());
  for (const double t :
       {-1e9, -1.0, 0.0, 0.5, 1e9, std::numeric_limits<double>::infinity(), std::numeric_limits<double>::quiet_NaN()}) {
    expect_identical(traj.pose_at(t), kStart, "t = " + std::to_string(t));
  }
}

TEST(TrajectoryBuilder, EmptyBuildHoldsTheStartPose) {
  const TrajectoryBuilder b(kTarget, 3.0);
  const Trajectory traj = b.build();
  EXPECT_EQ(traj.end_time_s(), 3.0);
  expect_identical(traj.pose_at(-10.0), kTarget);
  expect_identical(traj.pose_at(10.0), kTarget);
}

TEST(TrajectoryBuilder, HoldThenMoveKnownAnswers) {
  TrajectoryBuilder b(kStart, 1.0);
  ASSERT_TRUE(b.hold(2.0));
  ASSERT_TRUE(b.move_to(kTarget, 4.0));
  EXPECT_EQ(b.time_s(), 7.0);
  expect_identical(b.pose(), kTarget);
  const Trajectory traj = b.build();
  ASSERT_EQ(traj.segments().size(), 2u);
  EXPECT_EQ(traj.end_time_s(), 7.0);

  // Before the start and through the hold: the start pose.
  for (const double t : {-5.0, 0.0, 1.0, 2.0, 3.0}) expect_identical(traj.pose_at(t), kStart, std::to_string(t));
  // Middle of the move: smoothstep(0.5) = 0.5, so exactly halfway.
  const Pose mid = traj.pose_at(5.0);
  EXPECT_LT((mid.translation() - 0.5 * (kStart.translation() + kTarget.translation())).norm(), 1e-12);
  EXPECT_NEAR(rotation_distance_rad(kStart, mid), rotation_distance_rad(mid, kTarget), 1e-12);
  EXPECT_NEAR(rotation_distance_rad(kStart, mid), 0.5 * rotation_distance_rad(kStart, kTarget), 1e-12);
  // A quarter of the way in time: smoothstep(0.25) = 0.15625 of the way in space.
  const Pose quarter = traj.pose_at(4.0);
  const Eigen::Vector3d expected_quarter =
      kStart.translation() + 0.15625 * (kTarget.translation() - kStart.translation());
  EXPECT_LT((quarter.translation() - expected_quarter).norm(), 1e-12);
  EXPECT_NEAR(rotation_distance_rad(kStart, quarter), 0.15625 * rotation_distance_rad(kStart, kTarget), 1e-12);
  // The end and beyond.
  for (const double t : {7.0, 7.5, 1e6}) expect_identical(traj.pose_at(t), kTarget, std::to_string(t));
}

TEST(TrajectoryBuilder, EverySegmentAndKeyBoundaryIsContinuous) {
  const Trajectory traj = every_method();
  ASSERT_GE(traj.segments().size(), 7u);
  const double inf = std::numeric_limits<double>::infinity();
  std::vector<double> boundaries;
  for (std::size_t s = 0; s < traj.segments().size(); ++s) {
    const TrajectorySegment& seg = traj.segments()[s];
    if (s > 0) {
      EXPECT_EQ(seg.t_begin_s, traj.segments()[s - 1].t_end_s) << "segment " << s;
    }
    EXPECT_LT(seg.t_begin_s, seg.t_end_s) << "segment " << s;
    boundaries.push_back(seg.t_begin_s);
    if (const auto* w = std::get_if<WaypointMotion>(&seg.motion)) {
      for (const Keyframe& k : w->keys) boundaries.push_back(k.t_s);
    }
  }
  boundaries.push_back(traj.end_time_s());
  for (const double t : boundaries) {
    const Pose before = traj.pose_at(std::nextafter(t, -inf));
    const Pose at = traj.pose_at(t);
    const Pose after = traj.pose_at(std::nextafter(t, inf));
    EXPECT_LT(pose_gap(before, at), 1e-9) << "t = " << t;
    EXPECT_LT(pose_gap(at, after), 1e-9) << "t = " << t;
  }
  // Also no jumps anywhere: a dense sampling moves little from step to step.
  for (double t = 1.0; t < traj.end_time_s() + 1.0; t += 1e-3) {
    EXPECT_LT(translation_distance_mm(traj.pose_at(t), traj.pose_at(t + 1e-3)), 0.5) << "t = " << t;
  }
}

TEST(TrajectoryBuilder, GridVisitOfThePaperCalibrationRun) {
  const Pose T_world_grid = make_pose(Eigen::Vector3d(0.2, -0.1, 0.9), Eigen::Vector3d(-100, 50, -400));
  const Eigen::Quaterniond q_tool(Eigen::AngleAxisd(0.4, Eigen::Vector3d(1, 1, 0).normalized()));
  const double move_s = 1.5;
  const double dwell_s = 2.0;
  TrajectoryBuilder b(kStart, 10.0);
  ASSERT_TRUE(b.grid_visit(T_world_grid, {5, 5, 5}, 50.0, q_tool, move_s, dwell_s));
  const Trajectory traj = b.build();
  ASSERT_EQ(traj.segments().size(), 1u);
  EXPECT_NEAR(traj.end_time_s() - 10.0, 125 * (move_s + dwell_s), 1e-9);
  expect_identical(traj.pose_at(10.0), kStart);  // the first move starts at the current pose

  ASSERT_EQ(traj.dwells().size(), 125u);
  const Eigen::Quaterniond q_expected = T_world_grid.rotation() * q_tool;
  std::set<std::tuple<long, long, long>> seen;
  for (std::size_t n = 0; n < 125; ++n) {
    const Dwell& d = traj.dwells()[n];
    EXPECT_EQ(d.index, n);
    EXPECT_NEAR(d.t_begin_s, 10.0 + static_cast<double>(n) * (move_s + dwell_s) + move_s, 1e-9);
    EXPECT_NEAR(d.t_end_s - d.t_begin_s, dwell_s, 1e-9);
    if (n > 0) {
      EXPECT_NEAR(d.t_begin_s - traj.dwells()[n - 1].t_end_s, move_s, 1e-9);
    }
    // Held exactly still through the dwell.
    const Pose p = traj.pose_at(d.t_begin_s);
    expect_identical(traj.pose_at(0.5 * (d.t_begin_s + d.t_end_s)), p, "node " + std::to_string(n));
    expect_identical(traj.pose_at(d.t_end_s), p, "node " + std::to_string(n));
    EXPECT_LT(q_expected.angularDistance(p.rotation()), 1e-12);
    // On a grid node.
    const Eigen::Vector3d p_in_grid = T_world_grid.inverse() * p.translation();
    const Eigen::Vector3d node = (p_in_grid / 50.0).array().round();
    EXPECT_LT((p_in_grid - 50.0 * node).norm(), 1e-9) << "node " << n;
    EXPECT_GE(node.minCoeff(), 0.0);
    EXPECT_LE(node.maxCoeff(), 4.0);
    expect_identical(p, *Pose::from_quaternion(q_expected, T_world_grid * (50.0 * node)), "node " + std::to_string(n));
    seen.insert({std::lround(node.x()), std::lround(node.y()), std::lround(node.z())});
    if (n == 0) {
      EXPECT_EQ(node, Eigen::Vector3d::Zero());
    }
    // Snake order: neighbours.
    if (n > 0) {
      const Pose prev = traj.pose_at(traj.dwells()[n - 1].t_begin_s);
      EXPECT_NEAR(translation_distance_mm(prev, p), 50.0, 1e-9) << "node " << n;
    }
  }
  EXPECT_EQ(seen.size(), 125u);
  expect_identical(b.pose(), traj.pose_at(traj.end_time_s()));
}

TEST(TrajectoryBuilder, GridVisitWithOneNodeAlongSomeAxes) {
  TrajectoryBuilder b(kStart);
  ASSERT_TRUE(b.grid_visit(Pose::identity(), {1, 4, 1}, 10.0, Eigen::Quaterniond::Identity(), 1.0, 1.0));
  const Trajectory traj = b.build();
  ASSERT_EQ(traj.dwells().size(), 4u);
  for (std::size_t n = 0; n < 4; ++n) {
    const Pose p = traj.pose_at(traj.dwells()[n].t_begin_s);
    EXPECT_LT((p.translation() - Eigen::Vector3d(0, 10.0 * static_cast<double>(n), 0)).norm(), 1e-12);
  }
}

TEST(TrajectoryBuilder, RandomPosesStayInTheBoxAndAreSeeded) {
  const Eigen::Vector3d half(40, 25, 10);
  const double max_angle = 0.6;
  auto build = [&](std::uint64_t seed) {
    TrajectoryBuilder b(kStart);
    EXPECT_TRUE(b.random_poses(kTarget, half, max_angle, 200, 0.5, 0.25, seed));
    return b.build();
  };
  const Trajectory a = build(5);
  const Trajectory a_again = build(5);
  const Trajectory c = build(6);
  ASSERT_EQ(a.dwells().size(), 200u);
  EXPECT_NEAR(a.end_time_s(), 200 * 0.75, 1e-9);
  Eigen::Vector3d max_abs = Eigen::Vector3d::Zero();
  double max_seen_angle = 0.0;
  double differs = 0.0;
  for (std::size_t n = 0; n < 200; ++n) {
    const Dwell& d = a.dwells()[n];
    EXPECT_EQ(d.index, n);
    const Pose p = a.pose_at(d.t_begin_s);
    expect_identical(a.pose_at(d.t_end_s), p);
    const Eigen::Vector3d off = p.translation() - kTarget.translation();
    for (int k = 0; k < 3; ++k) EXPECT_LE(std::abs(off(k)), half(k)) << "pose " << n << " axis " << k;
    max_abs = max_abs.cwiseMax(off.cwiseAbs());
    const double angle = rotation_distance_rad(kTarget, p);
    EXPECT_LE(angle, max_angle + 1e-12) << "pose " << n;
    max_seen_angle = std::max(max_seen_angle, angle);
    expect_identical(a_again.pose_at(d.t_begin_s), p);
    differs = std::max(differs, pose_gap(c.pose_at(d.t_begin_s), p));
  }
  // The draws fill the box and the angle range.
  for (int k = 0; k < 3; ++k) EXPECT_GT(max_abs(k), 0.9 * half(k)) << "axis " << k;
  EXPECT_GT(max_seen_angle, 0.9 * max_angle);
  EXPECT_GT(differs, 1.0);
}

TEST(TrajectoryBuilder, SmoothRandomStaysWithinItsAmplitudesAndReturns) {
  const Eigen::Vector3d amp(20, 8, 3);
  const double amp_rad = 0.25;
  const double duration = 30.0;
  TrajectoryBuilder b(kStart, 1.0);
  ASSERT_TRUE(b.smooth_random(duration, amp, amp_rad, 0.5, 4.0, 123, 2.0));
  const Trajectory traj = b.build();
  ASSERT_EQ(traj.segments().size(), 2u);
  ASSERT_TRUE(std::holds_alternative<SmoothRandomMotion>(traj.segments()[0].motion));
  ASSERT_TRUE(std::holds_alternative<WaypointMotion>(traj.segments()[1].motion));
  EXPECT_NEAR(traj.end_time_s(), 1.0 + duration + 2.0, 1e-12);
  expect_identical(b.pose(), kStart);
  expect_identical(traj.pose_at(traj.end_time_s()), kStart);
  expect_same_pose(traj.pose_at(1.0), kStart, 1e-12);

  const auto& m = std::get<SmoothRandomMotion>(traj.segments()[0].motion);
  for (std::size_t d = 0; d < 6; ++d) {
    for (std::size_t i = 0; i < SmoothRandomMotion::kTerms; ++i) {
      EXPECT_GE(m.omega[d][i], 2.0 * std::numbers::pi / 4.0 - 1e-12);
      EXPECT_LE(m.omega[d][i], 2.0 * std::numbers::pi / 0.5 + 1e-12);
    }
  }

  Eigen::Vector3d max_abs = Eigen::Vector3d::Zero();
  double max_angle = 0.0;
  const double dt = 1e-3;
  Pose prev = traj.pose_at(1.0);
  for (double t = 1.0; t <= 1.0 + duration + 2.0; t += dt) {
    const Pose p = traj.pose_at(t);
    const Eigen::Vector3d off = p.translation() - kStart.translation();
    for (int k = 0; k < 3; ++k) EXPECT_LE(std::abs(off(k)), amp(k) + 1e-9) << "t = " << t << " axis " << k;
    max_abs = max_abs.cwiseMax(off.cwiseAbs());
    const double angle = rotation_distance_rad(kStart, p);
    EXPECT_LE(angle, amp_rad + 1e-9) << "t = " << t;
    max_angle = std::max(max_angle, angle);
    // Continuous: |velocity| <= sum a_i omega_i <= amplitude * pi / min_period per axis.
    EXPECT_LT(translation_distance_mm(prev, p), (amp.norm() * std::numbers::pi / 0.5) * dt * 1.01 + 1e-9) << t;
    prev = p;
  }
  // It does move, by a fair part of the allowed range.
  for (int k = 0; k < 3; ++k) EXPECT_GT(max_abs(k), 0.25 * amp(k)) << "axis " << k;
  EXPECT_GT(max_angle, 0.1 * amp_rad);

  // Same seed, same motion; another seed, another.
  TrajectoryBuilder same(kStart, 1.0);
  ASSERT_TRUE(same.smooth_random(duration, amp, amp_rad, 0.5, 4.0, 123, 2.0));
  TrajectoryBuilder other(kStart, 1.0);
  ASSERT_TRUE(other.smooth_random(duration, amp, amp_rad, 0.5, 4.0, 124, 2.0));
  expect_identical(same.build().pose_at(12.345), traj.pose_at(12.345));
  EXPECT_GT(pose_gap(other.build().pose_at(12.345), traj.pose_at(12.345)), 1e-3);
}

TEST(TrajectoryBuilder, ZeroAmplitudeSmoothRandomHoldsStill) {
  TrajectoryBuilder b(kStart);
  ASSERT_TRUE(b.smooth_random(5.0, Eigen::Vector3d::Zero(), 0.0, 1.0, 1.0, 1));
  const Trajectory traj = b.build();
  for (double t = 0.0; t <= 6.0; t += 0.25) expect_same_pose(traj.pose_at(t), kStart, 1e-12, std::to_string(t));
}

TEST(TrajectoryBuilder, InvalidArgumentsNameTheArgument) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  const Eigen::Quaterniond qi = Eigen::Quaterniond::Identity();
  const Eigen::Vector3d box(10, 10, 10);
  const Eigen::Vector3d amp(1, 1, 1);
  struct Case {
    std::function<Result<void>(TrajectoryBuilder&)> call;
    std::string message;
  };
  const std::vector<Case> cases = {
      {[](TrajectoryBuilder& b) { return b.hold(0.0); }, "hold: duration_s = 0 must be > 0"},
      {[&](TrajectoryBuilder& b) { return b.hold(nan); }, "hold: duration_s = nan"},
      {[&](TrajectoryBuilder& b) { return b.move_to(kTarget, -2.5); }, "move_to: duration_s = -2.5 must be > 0"},
      {[&](TrajectoryBuilder& b) { return b.move_to(kTarget, inf); }, "move_to: duration_s = inf"},
      {[&](TrajectoryBuilder& b) {
         return b.grid_visit(Pose{}, {5, 5, 5}, 50.0, qi, 1.0, -1.0);
       },
       "grid_visit: dwell_s = -1 must be > 0"},
      {[&](TrajectoryBuilder& b) {
         return b.grid_visit(Pose{}, {5, 5, 5}, 50.0, qi, 0.0, 1.0);
       },
       "grid_visit: move_s = 0"},
      {[&](TrajectoryBuilder& b) {
         return b.grid_visit(Pose{}, {5, 0, 5}, 50.0, qi, 1.0, 1.0);
       },
       "grid_visit: counts[1] = 0 must be >= 1"},
      {[&](TrajectoryBuilder& b) {
         return b.grid_visit(Pose{}, {5, 5, 5}, -50.0, qi, 1.0, 1.0);
       },
       "grid_visit: spacing_mm = -50"},
      {[&](TrajectoryBuilder& b) {
         return b.grid_visit(Pose{}, {5, 5, 5}, 50.0, Eigen::Quaterniond(2, 0, 0, 0), 1.0, 1.0);
       },
       "grid_visit: tool_rotation"},
      {[&](TrajectoryBuilder& b) { return b.random_poses(kTarget, box, 0.5, 0, 1.0, 1.0, 1); },
       "random_poses: count = 0"},
      {[&](TrajectoryBuilder& b) { return b.random_poses(kTarget, Eigen::Vector3d(1, 1, -1), 0.5, 3, 1.0, 1.0, 1); },
       "random_poses: half_extent_mm[2] = -1"},
      {[&](TrajectoryBuilder& b) { return b.random_poses(kTarget, box, -0.5, 3, 1.0, 1.0, 1); },
       "random_poses: max_angle_rad = -0.5"},
      {[&](TrajectoryBuilder& b) { return b.random_poses(kTarget, box, 0.5, 3, 1.0, 0.0, 1); },
       "random_poses: dwell_s = 0"},
      {[&](TrajectoryBuilder& b) { return b.smooth_random(0.0, amp, 0.1, 1.0, 2.0, 1); },
       "smooth_random: duration_s = 0"},
      {[&](TrajectoryBuilder& b) { return b.smooth_random(5.0, Eigen::Vector3d(1, -3, 1), 0.1, 1.0, 2.0, 1); },
       "smooth_random: amplitude_mm[1] = -3"},
      {[&](TrajectoryBuilder& b) { return b.smooth_random(5.0, amp, -0.1, 1.0, 2.0, 1); },
       "smooth_random: amplitude_rad = -0.1"},
      {[&](TrajectoryBuilder& b) { return b.smooth_random(5.0, amp, 0.1, 0.0, 2.0, 1); },
       "smooth_random: min_period_s = 0"},
      {[&](TrajectoryBuilder& b) { return b.smooth_random(5.0, amp, 0.1, 3.0, 2.0, 1); },
       "smooth_random: max_period_s = 2"},
      {[&](TrajectoryBuilder& b) { return b.smooth_random(5.0, amp, 0.1, 1.0, 2.0, 1, 0.0); },
       "smooth_random: return_s = 0"},
  };
  for (const Case& c : cases) {
    TrajectoryBuilder b(kStart, 4.0);
    ASSERT_TRUE(b.hold(1.0));
    const Result<void> r = c.call(b);
    ASSERT_FALSE(r) << c.message;
    EXPECT_EQ(r.error().code, ErrorCode::InvalidArgument) << c.message;
    EXPECT_NE(r.error().message.find(c.message), std::string::npos) << r.error().message;
    // A failed call appends nothing.
    EXPECT_EQ(b.time_s(), 5.0) << c.message;
    expect_identical(b.pose(), kStart, c.message);
    EXPECT_EQ(b.build().segments().size(), 1u) << c.message;
    EXPECT_TRUE(b.build().dwells().empty()) << c.message;
  }
}

TEST(Trajectory, RandomOrderQueriesMatchALinearScan) {
  const Trajectory traj = every_method();
  std::mt19937_64 rng(2024);
  std::uniform_real_distribution<double> time(0.0, traj.end_time_s() + 2.0);
  std::vector<double> times;
  times.reserve(5000);
  for (int i = 0; i < 5000; ++i) times.push_back(time(rng));
  for (const TrajectorySegment& s : traj.segments()) {
    times.push_back(s.t_begin_s);
    times.push_back(s.t_end_s);
    if (const auto* w = std::get_if<WaypointMotion>(&s.motion)) {
      for (const Keyframe& k : w->keys) times.push_back(k.t_s);
    }
  }
  std::shuffle(times.begin(), times.end(), rng);
  for (const double t : times) {
    const Pose expected = reference_pose_at(traj, t);
    const Pose got = traj.pose_at(t);
    EXPECT_LT(pose_gap(expected, got), 1e-9) << "t = " << t;
  }
  // Repeating a query gives the same answer bit for bit (no hidden state).
  for (std::size_t i = 0; i < 100; ++i) expect_identical(traj.pose_at(times[i]), traj.pose_at(times[i]));
}

TEST(Trajectory, DwellsOfAllSegmentsAreInTimeOrder) {
  const Trajectory traj = every_method();
  ASSERT_EQ(traj.dwells().size(), 12u + 6u);
  for (std::size_t n = 0; n < traj.dwells().size(); ++n) {
    const Dwell& d = traj.dwells()[n];
    EXPECT_LT(d.t_begin_s, d.t_end_s);
    if (n > 0) {
      EXPECT_LE(traj.dwells()[n - 1].t_end_s, d.t_begin_s);
    }
    EXPECT_EQ(d.index, n < 12 ? n : n - 12);  // numbered per segment
  }
}

}  // namespace
}  // namespace hybridtrack::sim

namespace hybridtrack::sim {
namespace {

TEST(SurfaceTrace, StaysOnTheSphereFromPoleToRimAndIsContinuous) {
  const Pose start = *Pose::from_rotation_vector(Eigen::Vector3d(0.2, 0, 0), Eigen::Vector3d(0, 0, 500));
  TrajectoryBuilder b(start);
  const Eigen::Vector3d c(10, -20, 30);
  ASSERT_TRUE(b.surface_trace(c, 90.0, Eigen::Vector3d(0, 0, 2), deg_to_rad(60.0), 4.0, 20.0, 2.0));
  const Trajectory t = b.build();
  EXPECT_DOUBLE_EQ(t.end_time_s(), 22.0);
  // Arrives at the pole after the move, ends on the rim 60 deg from it.
  EXPECT_LT((t.pose_at(2.0).translation() - (c + Eigen::Vector3d(0, 0, 90))).norm(), 1e-9);
  const Eigen::Vector3d rim = t.pose_at(22.0).translation() - c;
  EXPECT_NEAR(rim.norm(), 90.0, 1e-9);
  EXPECT_NEAR(std::acos(rim.z() / 90.0), deg_to_rad(60.0), 1e-9);
  Pose previous = t.pose_at(2.0);
  for (double s = 2.0; s <= 22.0; s += 0.01) {
    const Pose p = t.pose_at(s);
    EXPECT_NEAR((p.translation() - c).norm(), 90.0, 1e-9);
    EXPECT_LT(translation_distance_mm(p, previous), 2.0);  // no jumps at 10 ms steps
    EXPECT_LT(rotation_distance_rad(p, start), 1e-12);     // rotation held
    previous = p;
  }
}

TEST(SurfaceTrace, RejectsBadArguments) {
  TrajectoryBuilder b(Pose{});
  auto r = b.surface_trace(Eigen::Vector3d::Zero(), -1.0, Eigen::Vector3d::UnitZ(), 0.5, 2.0, 10.0, 1.0);
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("radius_mm"), std::string::npos);
  EXPECT_FALSE(b.surface_trace(Eigen::Vector3d::Zero(), 50.0, Eigen::Vector3d::Zero(), 0.5, 2.0, 10.0, 1.0));
  EXPECT_FALSE(b.surface_trace(Eigen::Vector3d::Zero(), 50.0, Eigen::Vector3d::UnitZ(), 4.0, 2.0, 10.0, 1.0));
  EXPECT_DOUBLE_EQ(b.time_s(), 0.0);  // nothing appended
}

}  // namespace
}  // namespace hybridtrack::sim
