#pragma once
// Helpers shared by the detector tests: the paper's plate and a three-sensor stylus, random
// rotations and directions, clean sensor quality, snapshots of readings, and the tolerance of
// a Monte-Carlo false-alarm rate.
#include <cmath>
#include <random>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "hybridtrack/detection/body_snapshot.hpp"

namespace hybridtrack::detection::testing {

/// The paper's plate: two sensors 103 mm apart on its x axis.
inline RigidBody plate() {
  return RigidBody{"Plate", {"s0", "s1"}, {Eigen::Vector3d(-51.5, 0.0, 0.0), Eigen::Vector3d(51.5, 0.0, 0.0)}, {}};
}

/// A stylus with three sensors that are not on one line (mm, body frame).
inline RigidBody stylus() {
  return RigidBody{"Stylus",
                   {"s0", "s1", "s2"},
                   {Eigen::Vector3d(0.0, 0.0, 0.0), Eigen::Vector3d(60.0, 0.0, 0.0), Eigen::Vector3d(20.0, 40.0, 10.0)},
                   {}};
}

/// An undistorted Aurora-like quality value of a sensor at `range_mm` from the field
/// generator: 0.001 at 305 mm, growing with the cube of the range, chi-distributed.
inline double clean_quality(std::mt19937_64& rng, double range_mm) {
  std::chi_squared_distribution<double> chi2(3.0);
  return 0.001 * std::pow(range_mm / 305.0, 3.0) * std::sqrt(chi2(rng) / 3.0);
}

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
