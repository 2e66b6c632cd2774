#pragma once
// Random point sets and transforms shared by the registration tests.
#include <random>
#include <vector>

#include <Eigen/Core>

#include "hybridtrack/core/pose.hpp"

namespace hybridtrack::registration::testing {

inline Pose random_pose(std::mt19937_64& rng, double max_translation_mm = 1000.0) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::uniform_real_distribution<double> t(-max_translation_mm, max_translation_mm);
  Eigen::Quaterniond q(u(rng), u(rng), u(rng), u(rng));
  q.normalize();
  return *Pose::from_quaternion(q, Eigen::Vector3d(t(rng), t(rng), t(rng)));
}

inline std::vector<Eigen::Vector3d> random_points(std::mt19937_64& rng, std::size_t n, double half_extent_mm = 100.0) {
  std::uniform_real_distribution<double> u(-half_extent_mm, half_extent_mm);
  std::vector<Eigen::Vector3d> out;
  for (std::size_t i = 0; i < n; ++i) out.emplace_back(u(rng), u(rng), u(rng));
  return out;
}

inline std::vector<Eigen::Vector3d> transformed(const Pose& T, const std::vector<Eigen::Vector3d>& points,
                                                std::mt19937_64* rng = nullptr, double sigma_per_axis_mm = 0.0) {
  std::normal_distribution<double> n(0.0, sigma_per_axis_mm > 0.0 ? sigma_per_axis_mm : 1.0);
  std::vector<Eigen::Vector3d> out;
  for (const auto& p : points) {
    Eigen::Vector3d q = T * p;
    if (rng != nullptr && sigma_per_axis_mm > 0.0) q += Eigen::Vector3d(n(*rng), n(*rng), n(*rng));
    out.push_back(q);
  }
  return out;
}

}  // namespace hybridtrack::registration::testing
