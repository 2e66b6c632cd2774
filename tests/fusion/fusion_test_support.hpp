#pragma once
// Small helpers shared by the fusion tests: poses from a quaternion and a translation,
// rotations from an axis and angle, Gaussian 3-vectors from a seeded generator, the sensor
// layout of the three-sensor test stylus, and a pose comparison.

#include <gtest/gtest.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <random>
#include <vector>

#include "hybridtrack/core/pose.hpp"

namespace hybridtrack::fusion::testing {

/// A pose from any non-zero quaternion (normalised here) and a translation (mm).
inline Pose make_pose(const Eigen::Quaterniond& q, const Eigen::Vector3d& p) {
  return *Pose::from_quaternion(q.normalized(), p);
}

/// Three independent N(0, sigma^2) draws.
inline Eigen::Vector3d gaussian3(std::mt19937_64& rng, double sigma) {
  std::normal_distribution<double> n(0.0, sigma);
  return {n(rng), n(rng), n(rng)};
}

/// The rotation of `rad` about `axis` (any length but zero).
inline Eigen::Quaterniond axis_angle(double rad, const Eigen::Vector3d& axis) {
  return Eigen::Quaterniond(Eigen::AngleAxisd(rad, axis.normalized()));
}

/// Where the test stylus's three EM sensors sit in its body frame (mm).
inline const std::vector<Eigen::Vector3d> kLayout = {{-100.0, 0.0, -5.0}, {30.0, 30.0, -10.0}, {30.0, -30.0, -10.0}};

/// Expects `a` within `tol_mm` and `tol_rad` of `b`.
inline void expect_pose_near(const Pose& a, const Pose& b, double tol_mm, double tol_rad) {
  EXPECT_LT(translation_distance_mm(a, b), tol_mm);
  EXPECT_LT(rotation_distance_rad(a, b), tol_rad);
}

}  // namespace hybridtrack::fusion::testing
