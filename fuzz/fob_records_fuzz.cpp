// Fuzz target: a Flock of Birds byte stream (the first byte picks the record layout and the
// scale, as a driver configured for it would read) through the framer and the record decoder.
#include <cstddef>
#include <cstdint>
#include <span>

#include "hybridtrack/devices/protocol/fob_framer.hpp"
#include "hybridtrack/devices/protocol/fob_record.hpp"

using namespace hybridtrack::devices;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size < 1) return 0;
  const std::uint8_t pick = data[0];
  constexpr FobRecordFormat kFormats[] = {FobRecordFormat::PositionAngles, FobRecordFormat::PositionMatrix,
                                          FobRecordFormat::PositionQuaternion};
  const FobRecordLayout layout{kFormats[pick % 3], (pick & 0x04) != 0, (pick & 0x08) != 0};
  const FobPositionScale scale = (pick & 0x10) != 0 ? FobPositionScale::Inches72 : FobPositionScale::Inches36;
  FobFramer framer(layout);
  framer.feed(std::span<const std::uint8_t>(data + 1, size - 1), [&](std::span<const std::uint8_t> record) {
    auto m = decode_fob_record(record, layout, scale);
    if (m) (void)fob_pose(*m);
  });
  return 0;
}
