#include "hybridtrack/sim/scenarios.hpp"

#include <algorithm>
#include <filesystem>

#include <fmt/format.h>
#include <fmt/ranges.h>

#include "embedded_scenarios.hpp"
#include "hybridtrack/io/text_file.hpp"
#include "hybridtrack/sim/scene_file.hpp"
#include "hybridtrack/sim/world_family.hpp"

namespace hybridtrack::sim {

std::vector<std::string> builtin_scenario_names() {
  std::vector<std::string> names;
  names.reserve(detail::kEmbeddedScenarios.size());
  for (const auto& s : detail::kEmbeddedScenarios) names.emplace_back(s.name);
  std::sort(names.begin(), names.end());
  return names;
}

std::string_view builtin_scenario_text(std::string_view name) {
  for (const auto& s : detail::kEmbeddedScenarios) {
    if (s.name == name) return s.text;
  }
  return {};
}

Result<Scene> load_scenario(std::string_view name_or_path) {
  auto world = parse_world_name(name_or_path);
  if (!world) return std::unexpected(world.error());
  if (*world) return generate_world(**world);
  if (const std::string_view text = builtin_scenario_text(name_or_path); !text.empty()) {
    return parse_scene(text, fmt::format("scenario {}", name_or_path));
  }
  std::error_code ec;
  const std::filesystem::path path(name_or_path);
  if (!std::filesystem::exists(path, ec)) {
    return fail(ErrorCode::NotFound, fmt::format("'{}' is neither a built-in scenario ({}) nor a scene file",
                                                 name_or_path, fmt::join(builtin_scenario_names(), ", ")));
  }
  return read_scene_file(path);
}

Result<std::string> scenario_identity(std::string_view name_or_path) {
  auto world = parse_world_name(name_or_path);
  if (!world) return std::unexpected(world.error());
  if (*world) return fmt::format("world:{} (generator {})", **world, kWorldGeneratorVersion);
  if (const std::string_view text = builtin_scenario_text(name_or_path); !text.empty()) return std::string(text);
  return io::read_text_file(std::filesystem::path(name_or_path));
}

}  // namespace hybridtrack::sim
