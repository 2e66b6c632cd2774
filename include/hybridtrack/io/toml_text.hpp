#pragma once
/// Small helpers shared by the TOML readers (run config, scene file): key paths for error
/// messages ("tools[0].start"), how a value is named and shown, and where it is in the file.

#include <toml++/toml.h>

#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

namespace hybridtrack::io {

/// The key path of `key` inside the table at `path`: "a.b", or just "b" when `path` is empty.
[[nodiscard]] std::string key_path_child(std::string_view path, std::string_view key);

/// The key path of element `index` of the array at `path`: "a[3]".
[[nodiscard]] std::string key_path_element(std::string_view path, std::size_t index);

/// The node's TOML type in words: "table", "integer", "floating-point number", ...;
/// "nothing" for an empty node.
[[nodiscard]] std::string_view toml_type_name(const toml::node& node);

/// The value as it would appear in the file (arrays abbreviated after 8 elements, tables
/// as "{...}", a whole float kept recognisable as one: "5.0", not "5").
[[nodiscard]] std::string toml_value_text(const toml::node& node);

/// Type and value for "expected X, got Y" messages: "string \"abc\"", "integer 5",
/// "array [1, 2]"; "a table" for a table.
[[nodiscard]] std::string toml_describe(const toml::node& node);

/// The 1-based line where the node starts in its source, or 0 if unknown.
[[nodiscard]] std::uint32_t toml_line(const toml::node& node);

/// A table being read: the table, its key path ("tools[0].start", "devices.em"; empty for
/// the root) and its line (0 for the root).
struct TomlTable {
  const toml::table* table = nullptr;
  std::string path;
  std::uint32_t line = 0;
};

}  // namespace hybridtrack::io
