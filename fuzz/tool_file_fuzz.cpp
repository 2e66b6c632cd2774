// Fuzz target: tool files (TOML).
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "hybridtrack/io/tool_file.hpp"

using namespace hybridtrack;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  auto tool = io::parse_tool_file(text, "fuzz.toml", "/tools");
  // What parses must write and read back.
  if (tool) (void)io::parse_tool_file(io::format_tool_file(*tool), "round-trip.toml");
  return 0;
}
