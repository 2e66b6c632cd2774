#include "hybridtrack/simdevices/environment_change.hpp"

#include <limits>

namespace hybridtrack::simdevices {
namespace {

/// A placement counts as unchanged within these (mm, rad).
constexpr double kSameTranslationMm = 0.01;
constexpr double kSameRotationRad = 1e-5;

bool same_pose(const Pose& a, const Pose& b) {
  return translation_distance_mm(a, b) <= kSameTranslationMm && rotation_distance_rad(a, b) <= kSameRotationRad;
}

}  // namespace

CalibratedEnvironment::CalibratedEnvironment(const sim::SimulatedWorld& world, double reference_time_s)
    : world_(world), T_world_em_(world.T_world_em(reference_time_s)) {
  for (std::size_t d = 0; d < world.scene().distorters.size(); ++d) {
    T_em_distorter_.push_back(T_em_distorter(d, reference_time_s));
  }
}

bool CalibratedEnvironment::emitter_moved(double t_s) const {
  return !same_pose(world_.T_world_em(t_s), T_world_em_);
}

bool CalibratedEnvironment::distorter_moved(std::size_t d, double t_s) const {
  return !same_pose(T_em_distorter(d, t_s), T_em_distorter_[d]);
}

Pose CalibratedEnvironment::T_em_distorter(std::size_t d, double t_s) const {
  return world_.T_world_em(t_s).inverse() * world_.scene().distorters[d].T_world_distorter.pose_at(t_s);
}

double first_environment_change_s(const sim::SimulatedWorld& world, double reference_time_s) {
  const CalibratedEnvironment reference(world, reference_time_s);
  const double dt = world.em_period_s();
  for (std::size_t k = 0;; ++k) {
    const double t = static_cast<double>(k) * dt;
    if (t >= world.scene().duration_s) break;
    if (reference.emitter_moved(t)) return t;
    for (std::size_t d = 0; d < reference.distorters(); ++d) {
      if (reference.distorter_moved(d, t)) return t;
    }
  }
  return std::numeric_limits<double>::infinity();
}

}  // namespace hybridtrack::simdevices
