#include "hybridtrack/detection/body_snapshot.hpp"

#include <fmt/format.h>

namespace hybridtrack::detection {

RigidBody rigid_body_of(const ToolDefinition& tool) {
  RigidBody body;
  body.name = tool.name;
  bool orientations = true;
  for (const ToolSensor& s : tool.sensors) {
    body.sensors.push_back(s.name);
    body.p_sensor_in_body_mm.push_back(s.T_tool_sensor.translation());
    body.q_body_sensor.push_back(s.T_tool_sensor.rotation());
    orientations = orientations && s.orientation_known;
  }
  if (!orientations) body.q_body_sensor.clear();  // positions only
  return body;
}

Result<void> validate_position_count(const RigidBody& body) {
  const std::size_t n = body.p_sensor_in_body_mm.size();
  if (n == 0) {
    return fail(ErrorCode::InvalidArgument, fmt::format("body '{}' has no sensor positions", body.name));
  }
  if (body.sensors.size() != n) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("body '{}' names {} sensors but gives {} positions", body.name, body.sensors.size(), n));
  }
  return {};
}

}  // namespace hybridtrack::detection
