// Fuzz target: calibration files (JSON with a CRC-32): as given, and with the checksum made right.
#include <cstddef>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <string_view>

#include "hybridtrack/field/calibration_file.hpp"

using namespace hybridtrack;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  (void)field::parse_calibration(text, "fuzz.json");
  // Past the checksum: the same JSON with its checksum made right, so the fields are read.
  nlohmann::json j = nlohmann::json::parse(text, nullptr, false);
  if (j.is_object()) {
    j["checksum"] = field::calibration_checksum(j);
    (void)field::parse_calibration(j.dump(), "fuzz.json");
  }
  return 0;
}
