#pragma once
// Small helpers shared by the fusion tests: poses from a quaternion and a translation, and
// Gaussian 3-vectors from a seeded generator.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <random>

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

}  // namespace hybridtrack::fusion::testing
