#pragma once
// Synthetic distortion fields and samples shared by the field-model tests.
#include <functional>
#include <random>

#include <Eigen/Core>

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

}  // namespace hybridtrack::field::testing
