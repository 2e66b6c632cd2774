#pragma once
/// The scenarios shipped with hybridtrack (`configs/scenarios/*.toml`, embedded in the
/// program at build time so they work from any folder): `paper-lab`, the paper's
/// laboratory experiments, and `or-case`, an operating-room case.

#include <string>
#include <string_view>
#include <vector>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/sim/scene.hpp"

namespace hybridtrack::sim {

/// Names of the built-in scenarios, sorted.
[[nodiscard]] std::vector<std::string> builtin_scenario_names();

/// The TOML text of a built-in scenario, or an empty view when there is none by that name.
[[nodiscard]] std::string_view builtin_scenario_text(std::string_view name);

/// A built-in scenario by name, a generated world "world:N" (`world_family.hpp`), else a
/// scene file by path. Fails naming both the built-in names and the path when neither
/// exists, or with the scene file's or the generator's error.
[[nodiscard]] Result<Scene> load_scenario(std::string_view name_or_path);

/// What identifies the scene `load_scenario` gives, for caches of what is derived from it:
/// a built-in scenario's text, "world:N (generator V)" for a generated world, a scene
/// file's text. Fails as `load_scenario` does.
[[nodiscard]] Result<std::string> scenario_identity(std::string_view name_or_path);

}  // namespace hybridtrack::sim
