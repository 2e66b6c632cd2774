#include "hybridtrack/session/freehand_pairs.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

namespace hybridtrack::session {
namespace {

struct Frame {
  double t_s;  ///< measurement instant on the host clock (s)
  Pose T_opt_tool;
};

/// The last frame at or before t (index), or frames.size() when none.
std::size_t at_or_before(const std::vector<Frame>& frames, double t_s) {
  const auto it = std::upper_bound(frames.begin(), frames.end(), t_s, [](double t, const Frame& f) { return t < f.t_s; });
  return it == frames.begin() ? frames.size() : static_cast<std::size_t>(it - frames.begin()) - 1;
}

}  // namespace

io::CalibrationPairs freehand_pairs(const std::vector<Sample>& optical, const std::vector<Sample>& em,
                                    const std::vector<ToolDefinition>& tools, const FreehandPairOptions& options) {
  io::CalibrationPairs pairs;
  for (const ToolDefinition& tool : tools) {
    if (!tool.has_optical() || !tool.has_em()) continue;
    std::vector<Frame> frames;
    for (const Sample& s : optical) {
      if (s.sensor_id != tool.optical->channel || s.status != TrackingStatus::Ok) continue;
      const double t = s.time.host_s - options.optical_latency_s;
      if (!frames.empty() && !(t > frames.back().t_s)) continue;
      frames.push_back(Frame{t, s.pose});
    }
    if (frames.size() < 3) continue;
    for (const ToolSensor& sensor : tool.sensors) {
      if (sensor.dof != 6 || !sensor.orientation_known) continue;
      const std::string name = tool.name + "/" + sensor.name;
      const Eigen::Vector3d& p_tool_sensor = sensor.T_tool_sensor.translation();
      Eigen::Vector3d last = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
      for (std::size_t i = 0; i < em.size(); ++i) {
        const Sample& s = em[i];
        if (s.sensor_id != sensor.channel || s.status != TrackingStatus::Ok) continue;
        const double t = s.time.host_s - options.em_latency_s;
        const std::size_t a = at_or_before(frames, t);
        if (a >= frames.size() || a + 1 >= frames.size()) continue;
        const Frame& fa = frames[a];
        const Frame& fb = frames[a + 1];
        if (fb.t_s - fa.t_s > options.max_frame_gap_s) continue;
        // Speeds over the frames about speed_span_s / 2 either side of the reading.
        const std::size_t f0 = at_or_before(frames, t - 0.5 * options.speed_span_s);
        std::size_t f1 = at_or_before(frames, t + 0.5 * options.speed_span_s);
        if (f0 >= frames.size() || f1 >= frames.size()) continue;
        if (f1 + 1 < frames.size()) ++f1;
        const double span = frames[f1].t_s - frames[f0].t_s;
        if (!(span > 0.0) || span > options.speed_span_s + 2.0 * options.max_frame_gap_s) continue;
        const double speed =
            (frames[f1].T_opt_tool * p_tool_sensor - frames[f0].T_opt_tool * p_tool_sensor).norm() / span;
        const double angular =
            rotation_distance_rad(frames[f0].T_opt_tool, frames[f1].T_opt_tool) * 180.0 / std::numbers::pi / span;
        if (!(speed < options.max_speed_mm_s) || !(angular < options.max_angular_speed_deg_s)) continue;
        const double u = std::clamp((t - fa.t_s) / (fb.t_s - fa.t_s), 0.0, 1.0);
        const Pose T_opt_sensor = interpolate(fa.T_opt_tool, fb.T_opt_tool, u) * sensor.T_tool_sensor;
        if ((T_opt_sensor.translation() - last).norm() < options.min_spacing_mm) continue;
        last = T_opt_sensor.translation();
        pairs.p_em.push_back(s.pose.translation());
        pairs.q_em.push_back(s.pose.rotation());
        pairs.p_opt.push_back(T_opt_sensor.translation());
        pairs.q_opt.push_back(T_opt_sensor.rotation());
        pairs.sensor.push_back(name);
        pairs.line.push_back(i);
      }
    }
  }
  return pairs;
}

}  // namespace hybridtrack::session
