#pragma once
// Helpers shared by the detector tests: random rotations and directions, snapshots of
// readings, and the tolerance of a Monte-Carlo false-alarm rate.
#include <cmath>
#include <random>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "hybridtrack/detection/body_snapshot.hpp"

namespace hybridtrack::detection::testing {

/// A rotation uniform on SO(3) (normalised Gaussian quaternion).
inline Eigen::Quaterniond random_rotation(std::mt19937_64& rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  Eigen::Quaterniond q(n(rng), n(rng), n(rng), n(rng));
  return q.normalized();
}

/// A direction uniform on the unit sphere.
inline Eigen::Vector3d random_unit(std::mt19937_64& rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  return Eigen::Vector3d(n(rng), n(rng), n(rng)).normalized();
}

/// A snapshot over `readings` (which must outlive it), at t = 0, without an optical pose.
inline BodySnapshot snapshot_of(const std::vector<SensorReading>& readings) {
  BodySnapshot snap;
  snap.sensors = readings;
  return snap;
}

/// Four binomial standard deviations of a rate `alpha` measured over `samples` trials.
inline double binomial_tolerance(double alpha, int samples) {
  return 4.0 * std::sqrt(alpha * (1.0 - alpha) / static_cast<double>(samples));
}

}  // namespace hybridtrack::detection::testing
