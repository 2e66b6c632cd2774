// Fuzz target: the `hybridtrack run` configuration file (TOML).
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "hybridtrack/session/run_config.hpp"

using namespace hybridtrack;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  (void)session::parse_run_config(text, "fuzz.toml");
  return 0;
}
