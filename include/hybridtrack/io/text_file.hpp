#pragma once
/// Whole-file text reading and atomic writing (temp file in the same folder + rename), so
/// a reader never sees a half-written file.

#include <filesystem>
#include <string>
#include <string_view>

#include "hybridtrack/core/error.hpp"

namespace hybridtrack::io {

/// Reads a whole file into a string, or an `Io` error naming the path.
[[nodiscard]] Result<std::string> read_text_file(const std::filesystem::path& path);

/// Writes `content` to `path` atomically: a temporary file beside it is written, flushed
/// and renamed over `path`. On failure `path` is untouched and the error names it.
[[nodiscard]] Result<void> write_text_file_atomic(const std::filesystem::path& path, std::string_view content);

}  // namespace hybridtrack::io
