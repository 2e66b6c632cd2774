#pragma once
/// Solid obstacles that block the line of sight of the simulated optical tracker: a
/// capsule (a surgeon's arm or finger, a cable) and an oriented box (a drape, a monitor,
/// an instrument tray). Both live in one scene frame, called `world` here; the optical
/// tracker uses its camera-bar frame `opt` as that frame. Lengths are mm.
///
/// Blocking is exact: the open segment (end points excluded) must pass through the
/// open solid. A segment that only touches the surface (tangent to a capsule, lying in
/// a box face, grazing an edge) does not block. A zero-length segment blocks nothing.

#include <Eigen/Core>
#include <span>
#include <variant>

#include "hybridtrack/core/pose.hpp"

namespace hybridtrack::sim {

/// All points within `radius_mm` of the segment a-b (world frame, mm): a cylinder with
/// hemispherical caps. a == b gives a sphere.
struct Capsule {
  Eigen::Vector3d a = Eigen::Vector3d::Zero();  ///< first axis end point, world frame (mm)
  Eigen::Vector3d b = Eigen::Vector3d::Zero();  ///< second axis end point, world frame (mm)
  double radius_mm = 0.0;                       ///< radius (mm, > 0 to block anything)

  /// True when the open segment `from`-`to` (world frame, mm) passes closer than
  /// `radius_mm` to the axis segment a-b (exact segment-segment distance).
  [[nodiscard]] bool blocks(const Eigen::Vector3d& from, const Eigen::Vector3d& to) const;
};

/// An oriented box: |x_i| < half_extents_mm(i) in its own frame `box`, placed by
/// `T_world_box` (maps box-frame points into the world frame).
struct Box {
  Pose T_world_box;                                           ///< box frame into world frame (mm)
  Eigen::Vector3d half_extents_mm = Eigen::Vector3d::Zero();  ///< half side lengths along box x, y, z (mm)

  /// True when the open segment `from`-`to` (world frame, mm) passes through the box
  /// interior (slab test in the box frame).
  [[nodiscard]] bool blocks(const Eigen::Vector3d& from, const Eigen::Vector3d& to) const;
};

/// One obstacle of a scene.
using Occluder = std::variant<Capsule, Box>;

/// True when `occluder` blocks the open segment `from`-`to` (world frame, mm).
[[nodiscard]] bool blocks(const Occluder& occluder, const Eigen::Vector3d& from, const Eigen::Vector3d& to);

/// True when any of `occluders` blocks the open segment `from`-`to` (world frame, mm).
[[nodiscard]] bool any_blocks(std::span<const Occluder> occluders, const Eigen::Vector3d& from,
                              const Eigen::Vector3d& to);

/// Smallest distance between the closed segments p1-q1 and p2-q2 (mm), Ericson,
/// Real-Time Collision Detection (2005) 5.1.9. Handles parallel and zero-length segments.
[[nodiscard]] double segment_segment_distance_mm(const Eigen::Vector3d& p1, const Eigen::Vector3d& q1,
                                                 const Eigen::Vector3d& p2, const Eigen::Vector3d& q2);

}  // namespace hybridtrack::sim
