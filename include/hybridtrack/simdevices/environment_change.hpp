#pragma once
/// Whether a simulated room is still the one a calibration saw: the emitter where it was in
/// the world and every distorter where it was relative to the emitter at a reference time.
/// The start-up calibration of a scene runs up to its first change; the detection
/// experiment counts a cycle as "as calibrated" while nothing has changed.

#include <cstddef>
#include <vector>

#include "hybridtrack/core/pose.hpp"
#include "hybridtrack/sim/world.hpp"

namespace hybridtrack::simdevices {

/// The room as the calibration saw it: the emitter in the world and every distorter
/// relative to the emitter at the reference time. A placement counts as unchanged within
/// 0.01 mm and 1e-5 rad. Holds a reference to `world`, which must outlive it.
class CalibratedEnvironment {
 public:
  /// The environment of `world` at `reference_time_s` (s).
  CalibratedEnvironment(const sim::SimulatedWorld& world, double reference_time_s);
  /// The emitter has left its reference pose by `t_s`.
  [[nodiscard]] bool emitter_moved(double t_s) const;
  /// Distorter `d` is not where it was relative to the emitter at the reference time.
  [[nodiscard]] bool distorter_moved(std::size_t d, double t_s) const;
  /// Number of distorters of the scene (valid `d` of `distorter_moved`).
  [[nodiscard]] std::size_t distorters() const { return T_em_distorter_.size(); }

 private:
  [[nodiscard]] Pose T_em_distorter(std::size_t d, double t_s) const;
  const sim::SimulatedWorld& world_;
  Pose T_world_em_;
  std::vector<Pose> T_em_distorter_;
};

/// The first time (s) the environment differs from the one at `reference_time_s`: a
/// distorter moved relative to the emitter, or the emitter moved; scanned at the EM period.
/// +inf when it never does.
[[nodiscard]] double first_environment_change_s(const sim::SimulatedWorld& world, double reference_time_s = 0.0);

}  // namespace hybridtrack::simdevices
