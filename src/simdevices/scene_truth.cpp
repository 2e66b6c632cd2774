#include "hybridtrack/simdevices/scene_truth.hpp"

namespace hybridtrack::simdevices {

SceneTruth::SceneTruth(sim::Scene scene, std::vector<std::size_t> scene_tool, std::optional<std::size_t> reference_tool,
                       double time_offset_s)
    : scene_(std::move(scene)),
      scene_tool_(std::move(scene_tool)),
      reference_tool_(reference_tool),
      time_offset_s_(time_offset_s),
      T_opt_world_(scene_.T_world_opt.inverse()) {}

void SceneTruth::true_poses(double t_s, std::span<Pose> out) const {
  const double t = t_s + time_offset_s_;
  const std::size_t n = std::min(out.size(), scene_tool_.size());
  for (std::size_t k = 0; k < n; ++k) out[k] = T_opt_world_ * scene_.tools[scene_tool_[k]].T_world_tool.pose_at(t);
  if (!reference_tool_ || *reference_tool_ >= n) return;
  // T_ref_tool = T_opt_ref^-1 T_opt_tool for every tool but the reference itself.
  const Pose T_ref_opt = out[*reference_tool_].inverse();
  for (std::size_t k = 0; k < n; ++k) {
    if (k != *reference_tool_) out[k] = T_ref_opt * out[k];
  }
}

}  // namespace hybridtrack::simdevices
