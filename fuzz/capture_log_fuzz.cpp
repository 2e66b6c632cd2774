// Fuzz target: IGSTK serial capture logs (`decode`).
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "hybridtrack/devices/protocol/capture_log.hpp"

using namespace hybridtrack;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  (void)devices::parse_capture_log(text, "fuzz.txt");
  return 0;
}
