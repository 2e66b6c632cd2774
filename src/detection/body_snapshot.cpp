#include "hybridtrack/detection/body_snapshot.hpp"

#include <fmt/format.h>

namespace hybridtrack::detection {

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
