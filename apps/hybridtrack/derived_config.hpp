#pragma once
// A configuration file written from another (`calibrate-session`'s run.toml, `align-clocks
// --out`): the source's TOML with its relative input paths made absolute, then changed.

#include <toml++/toml.h>

#include <filesystem>
#include <functional>
#include <string>

#include "hybridtrack/core/error.hpp"

namespace hybridtrack::app {

/// Writes `out` atomically: the configuration file `source` with every relative input path
/// (calibration.file, tools.files, devices.*.file, devices.*.tool_files) made absolute against
/// its folder, `edit` applied, `header` as the first comment line. Fails naming the file.
[[nodiscard]] Result<void> write_derived_config(const std::string& source, const std::filesystem::path& out,
                                                const std::string& header,
                                                const std::function<void(toml::table&)>& edit);

}  // namespace hybridtrack::app
