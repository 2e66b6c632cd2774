// Fuzz target: PLUS sequence metafiles (.igs.mha), strict and recovering, and the import of their frames.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "hybridtrack/io/plus_sequence.hpp"
#include "hybridtrack/io/recording.hpp"

using namespace hybridtrack;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  if (auto s = io::parse_sequence(text, "fuzz.mha")) {
    (void)io::recording_from_sequence(*s);
    (void)io::import_plus_sequence(*s);
  }
  (void)io::parse_sequence_recovering(text, "fuzz.mha");
  return 0;
}
