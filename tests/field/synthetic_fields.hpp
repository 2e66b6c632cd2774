#pragma once
// Synthetic distortion fields and samples shared by the field-model tests, and the EM-to-optical
// registration and orientation distortion of the calibration tests.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>
#include <functional>
#include <random>

#include "hybridtrack/core/pose.hpp"
#include "hybridtrack/field/field_model.hpp"

namespace hybridtrack::field::testing {

/// A position-offset field Delta(p) (EM frame, mm).
using Field = std::function<Eigen::Vector3d(const Eigen::Vector3d&)>;

/// The test volume (EM frame, mm): a 200 x 200 x 200 mm box.
inline const Eigen::Vector3d kLow(-100.0, -100.0, -250.0);
inline const Eigen::Vector3d kHigh(100.0, 100.0, -50.0);

/// A point drawn uniformly in the test volume.
inline Eigen::Vector3d random_point(std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(0.0, 1.0);
  return kLow + (kHigh - kLow).cwiseProduct(Eigen::Vector3d(u(rng), u(rng), u(rng)));
}

/// An induced-dipole-like disturbance (1/r^3 shape) from below the volume, up to ~5-8 mm:
/// smooth, not polynomial.
inline Eigen::Vector3d dipole_field(const Eigen::Vector3d& p) {
  const Eigen::Vector3d source(30.0, -20.0, -450.0);
  const Eigen::Vector3d moment(0.3, -0.2, 1.0);
  const Eigen::Vector3d d = p - source;
  const double r = d.norm();
  const Eigen::Vector3d rhat = d / r;
  return 2.0e7 * (3.0 * moment.dot(rhat) * rhat - moment) / (r * r * r);
}

/// `n` samples at random points: reference = measured + field + isotropic noise (sigma per axis, mm).
inline FieldSamples make_samples(std::mt19937_64& rng, std::size_t n, const Field& field, double sigma_mm) {
  std::normal_distribution<double> noise(0.0, 1.0);
  FieldSamples s;
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d p = random_point(rng);
    const Eigen::Vector3d e(noise(rng), noise(rng), noise(rng));
    s.p_measured_em.push_back(p);
    s.p_reference_em.push_back(p + field(p) + sigma_mm * e);
  }
  return s;
}

/// The true registration of the EM frame into the optical frame: about 75 degrees about a
/// skew axis and about 1.2 m of translation.
inline const Pose kT_opt_em =
    *Pose::from_rotation_vector(Eigen::Vector3d(0.4, -0.3, 1.2), Eigen::Vector3d(350.0, -120.0, -1100.0));

/// A smooth orientation distortion of a few degrees (rotation vector, EM frame, rad).
inline Eigen::Vector3d orientation_distortion(const Eigen::Vector3d& p_em) {
  const double w = 2.0 * M_PI / 500.0;
  return 0.05 * Eigen::Vector3d(std::cos(w * p_em.x()), 0.5 + std::sin(w * p_em.y()), std::sin(w * p_em.z()));
}

/// The rotation of rotation vector `r` (rad).
inline Eigen::Quaterniond exp_so3(const Eigen::Vector3d& r) {
  return Pose::from_rotation_vector(r, Eigen::Vector3d::Zero())->rotation();
}

}  // namespace hybridtrack::field::testing
