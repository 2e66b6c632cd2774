// Fuzz target: scene files (TOML).
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "hybridtrack/sim/scene_file.hpp"

using namespace hybridtrack;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  (void)sim::parse_scene(text, "fuzz.toml");
  return 0;
}
