#pragma once
/// Reading a simulated operating room (`Scene`) from a TOML scene file. The format (keys,
/// units, frames, defaults, errors) is documented in `docs/scene-format.md`, whose first
/// example is parsed by the tests.
///
/// Every problem is an `Error` whose message starts with the source name and the line
/// ("scene.toml: line 12: tools[0].em_sensor[1].pose.position_mm: expected 3 numbers,
/// got 2"): TOML syntax errors (code Parse, with line and column), unknown keys, missing
/// required keys, wrong types and unknown enum strings (Parse), and values outside their
/// domain, duplicate names and physically invalid devices (InvalidArgument). No exception
/// escapes.

#include <filesystem>
#include <string>
#include <string_view>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/sim/scene.hpp"

namespace hybridtrack::sim {

/// Parses the TOML text of a scene file into a fully built `Scene` (trajectories built with
/// `TrajectoryBuilder`, tools and tracker validated). `source_name` (usually the file name)
/// starts every error message.
[[nodiscard]] Result<Scene> parse_scene(std::string_view toml_text, std::string source_name);

/// Reads and parses the scene file at `path`; error messages start with `path` as given.
/// Fails with Io when the file cannot be read, otherwise as `parse_scene`.
[[nodiscard]] Result<Scene> read_scene_file(const std::filesystem::path& path);

}  // namespace hybridtrack::sim
