// Fuzz target: NDI Track / ToolBox tab-separated exports.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "hybridtrack/io/ndi_track_export.hpp"

using namespace hybridtrack;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  auto recording = io::parse_ndi_track_export(text, "fuzz.tsv", {io::kPolarisFrameCounterHz});
  if (recording) (void)io::ndi_track_samples(*recording, 0, Source::Optical);
  return 0;
}
