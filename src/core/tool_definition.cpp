#include "hybridtrack/core/tool_definition.hpp"

#include <fmt/format.h>

#include <cmath>
#include <set>
#include <utility>

namespace hybridtrack {
namespace {

std::unexpected<Error> tool_error(const ToolDefinition& tool, const std::string& what) {
  return fail(ErrorCode::InvalidArgument, fmt::format("tool '{}': {}", tool.name, what));
}

}  // namespace

std::optional<std::uint32_t> optical_channel(const ToolDefinition& tool) {
  if (!tool.optical) return std::nullopt;
  return tool.optical->channel;
}

std::vector<std::uint32_t> em_channels(const ToolDefinition& tool) {
  std::vector<std::uint32_t> out;
  out.reserve(tool.sensors.size());
  for (const ToolSensor& s : tool.sensors) out.push_back(s.channel);
  return out;
}

Result<void> validate(const ToolDefinition& tool) {
  if (tool.name.empty()) return fail(ErrorCode::InvalidArgument, "a tool has an empty name");
  if (!tool.optical && tool.sensors.empty()) return tool_error(tool, "has neither an optical part nor an EM sensor");
  if (tool.optical) {
    for (std::size_t i = 0; i < tool.optical->markers_mm.size(); ++i) {
      if (!tool.optical->markers_mm[i].allFinite()) {
        return tool_error(tool, fmt::format("optical.markers_mm[{}] is not finite", i));
      }
    }
  }
  std::set<std::string> names;
  std::set<std::uint32_t> channels;
  for (std::size_t i = 0; i < tool.sensors.size(); ++i) {
    const ToolSensor& s = tool.sensors[i];
    if (s.name.empty()) return tool_error(tool, fmt::format("sensors[{}].name is empty", i));
    if (!names.insert(s.name).second) {
      return tool_error(tool, fmt::format("sensors[{}].name '{}' is used twice", i, s.name));
    }
    if (!channels.insert(s.channel).second) {
      return tool_error(tool, fmt::format("sensors[{}].channel {} is used twice", i, s.channel));
    }
    if (s.dof != 5 && s.dof != 6) return tool_error(tool, fmt::format("sensors[{}].dof {} is not 5 or 6", i, s.dof));
  }
  if (tool.p_tip_in_tool_mm && !tool.p_tip_in_tool_mm->allFinite()) return tool_error(tool, "tip is not finite");
  if (tool.limits.error_limit_mm && !(std::isfinite(*tool.limits.error_limit_mm) && *tool.limits.error_limit_mm > 0.0)) {
    return tool_error(tool, fmt::format("limits.error_limit_mm {} is not finite and > 0", *tool.limits.error_limit_mm));
  }
  return {};
}

Result<void> validate_tool_set(const std::vector<ToolDefinition>& tools) {
  std::set<std::string> names;
  std::set<std::uint32_t> optical, em;
  for (const ToolDefinition& tool : tools) {
    if (auto v = validate(tool); !v) return v;
    if (!names.insert(tool.name).second) {
      return fail(ErrorCode::InvalidArgument, fmt::format("tool name '{}' is used by two tools", tool.name));
    }
    if (tool.optical && !optical.insert(tool.optical->channel).second) {
      return fail(ErrorCode::InvalidArgument, fmt::format("tool '{}': optical channel {} is used by another tool",
                                                          tool.name, tool.optical->channel));
    }
    for (const ToolSensor& s : tool.sensors) {
      if (!em.insert(s.channel).second) {
        return fail(ErrorCode::InvalidArgument, fmt::format("tool '{}': EM channel {} (sensor '{}') is used by "
                                                            "another tool",
                                                            tool.name, s.channel, s.name));
      }
    }
  }
  return {};
}

}  // namespace hybridtrack
