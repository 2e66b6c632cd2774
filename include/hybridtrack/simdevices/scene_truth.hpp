#pragma once
/// The truth of a simulated scene as a session's truth source (`session::TruthSource`): each
/// tool's true pose at session time t, from the scene's trajectories (pure functions of
/// time), in the optical frame or relative to the reference tool, as the poses are served.
/// For emulated devices the scene's clock is the session's plus `time_offset_s` (the
/// emulators' `--epoch`). Only the judge sees it, never the estimator.

#include <cstddef>
#include <optional>
#include <span>
#include <vector>

#include "hybridtrack/core/pose.hpp"
#include "hybridtrack/session/pose_tally.hpp"
#include "hybridtrack/sim/scene.hpp"

namespace hybridtrack::simdevices {

class SceneTruth final : public session::TruthSource {
 public:
  /// `scene_tool[k]`: the scene tool of served tool k; `reference_tool`: the served tool
  /// poses are relative to (none: the optical frame).
  SceneTruth(sim::Scene scene, std::vector<std::size_t> scene_tool, std::optional<std::size_t> reference_tool,
             double time_offset_s);

  void true_poses(double t_s, std::span<Pose> out) const override;

 private:
  sim::Scene scene_;
  std::vector<std::size_t> scene_tool_;
  std::optional<std::size_t> reference_tool_;
  double time_offset_s_;
  Pose T_opt_world_;
};

}  // namespace hybridtrack::simdevices
