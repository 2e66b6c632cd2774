#include "hybridtrack/sim/occluders.hpp"

#include <algorithm>
#include <cmath>
#include <utility>

namespace hybridtrack::sim {

double segment_segment_distance_mm(const Eigen::Vector3d& p1, const Eigen::Vector3d& q1, const Eigen::Vector3d& p2,
                                   const Eigen::Vector3d& q2) {
  const Eigen::Vector3d d1 = q1 - p1;
  const Eigen::Vector3d d2 = q2 - p2;
  const Eigen::Vector3d r = p1 - p2;
  const double a = d1.squaredNorm();
  const double e = d2.squaredNorm();
  const double f = d2.dot(r);
  constexpr double kTiny = 1e-300;
  double s = 0.0;
  double t = 0.0;
  if (a <= kTiny && e <= kTiny) return r.norm();
  if (a <= kTiny) {
    t = std::clamp(f / e, 0.0, 1.0);
  } else {
    const double c = d1.dot(r);
    if (e <= kTiny) {
      s = std::clamp(-c / a, 0.0, 1.0);
    } else {
      const double b = d1.dot(d2);
      const double denom = a * e - b * b;  // >= 0; ~0 for parallel segments
      s = denom > 1e-14 * a * e ? std::clamp((b * f - c * e) / denom, 0.0, 1.0) : 0.0;
      t = (b * s + f) / e;
      if (t < 0.0) {
        t = 0.0;
        s = std::clamp(-c / a, 0.0, 1.0);
      } else if (t > 1.0) {
        t = 1.0;
        s = std::clamp((b - c) / a, 0.0, 1.0);
      }
    }
  }
  const Eigen::Vector3d c1 = p1 + s * d1;
  const Eigen::Vector3d c2 = p2 + t * d2;
  return (c1 - c2).norm();
}

bool Capsule::blocks(const Eigen::Vector3d& from, const Eigen::Vector3d& to) const {
  if (from == to || !(radius_mm > 0.0)) return false;
  // The closed-segment distance is the infimum over the open segment, so a strict
  // comparison gives exactly "the open segment enters the open solid".
  return segment_segment_distance_mm(from, to, a, b) < radius_mm;
}

bool Box::blocks(const Eigen::Vector3d& from, const Eigen::Vector3d& to) const {
  if (from == to) return false;
  const Pose T_box_world = T_world_box.inverse();
  const Eigen::Vector3d p0 = T_box_world * from;
  const Eigen::Vector3d d = T_box_world.rotation() * (to - from);
  double t_enter = 0.0;  // the open segment is p0 + t d, 0 < t < 1
  double t_exit = 1.0;
  for (int i = 0; i < 3; ++i) {
    const double h = half_extents_mm(i);
    if (!(h > 0.0)) return false;
    if (d(i) == 0.0) {
      if (std::abs(p0(i)) >= h) return false;  // parallel to the slab and outside (or on) it
      continue;
    }
    double t1 = (-h - p0(i)) / d(i);
    double t2 = (h - p0(i)) / d(i);
    if (t1 > t2) std::swap(t1, t2);
    t_enter = std::max(t_enter, t1);
    t_exit = std::min(t_exit, t2);
    if (t_enter >= t_exit) return false;
  }
  return true;
}

bool blocks(const Occluder& occluder, const Eigen::Vector3d& from, const Eigen::Vector3d& to) {
  return std::visit([&](const auto& solid) { return solid.blocks(from, to); }, occluder);
}

bool any_blocks(std::span<const Occluder> occluders, const Eigen::Vector3d& from, const Eigen::Vector3d& to) {
  return std::any_of(occluders.begin(), occluders.end(),
                     [&](const Occluder& occluder) { return blocks(occluder, from, to); });
}

}  // namespace hybridtrack::sim
