// Fuzz target: rigid-body files (JSON, `detect --body`).
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "hybridtrack/io/body_file.hpp"

using namespace hybridtrack;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  (void)io::parse_body_json(text, "fuzz.json");
  return 0;
}
