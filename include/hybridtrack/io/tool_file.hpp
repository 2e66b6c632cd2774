#pragma once
/// Tool files (TOML, docs/file-formats.md): one `ToolDefinition` each, written by the user
/// and completed by the commands that measure it (`hybridtrack handeye` writes a sensor's
/// T_tool_sensor, `hybridtrack pivot` the tip). The reader is strict: unknown keys, missing
/// keys and bad values are errors naming the file, the line and the key.
///
///   format = "hybridtrack-tool"
///   version = 1
///   name = "Stylus"
///   [optical]            channel = 1, rom = "stylus.rom" (relative to this file), markers_mm = [[x, y, z], ...]
///   [[sensors]]          name = "tip", channel = 2, dof = 6,
///                        T_tool_sensor = { position_mm = [...], quaternion = [w, x, y, z] },
///                        measured = true, provenance = "..."
///   [tip]                position_mm = [...], provenance = "..."
///   [limits]             error_limit_mm = 2.0

#include <filesystem>
#include <string>
#include <string_view>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/core/tool_definition.hpp"

namespace hybridtrack::io {

/// The value of "format".
inline constexpr std::string_view kToolFileFormat = "hybridtrack-tool";
/// The version this build writes and reads.
inline constexpr int kToolFileVersion = 1;

/// Parses tool file text; `source` names it in errors; a relative `rom` path is taken
/// relative to `base_dir`. The tool is checked with `validate`.
[[nodiscard]] Result<ToolDefinition> parse_tool_file(std::string_view text, std::string_view source,
                                                     const std::filesystem::path& base_dir = {});
/// Reads and checks a tool file.
[[nodiscard]] Result<ToolDefinition> read_tool_file(const std::filesystem::path& path);
/// The tool as tool file text; numbers in their shortest exact form, so reading it back
/// gives the same doubles. A rom path is written as given.
[[nodiscard]] std::string format_tool_file(const ToolDefinition& tool);
/// Writes `tool` to `path` atomically.
[[nodiscard]] Result<void> write_tool_file(const std::filesystem::path& path, const ToolDefinition& tool);

}  // namespace hybridtrack::io
