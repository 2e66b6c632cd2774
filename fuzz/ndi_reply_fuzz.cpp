// Fuzz target: NDI Combined API replies. The first byte picks the decoder (BX binary, TX, GX,
// PHSR, PHRQ text) and the reply option the host asked for; the rest is the device's reply.
#include <cstddef>
#include <cstdint>
#include <span>
#include <string_view>

#include "hybridtrack/devices/protocol/ndi_protocol.hpp"

using namespace hybridtrack::devices;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size < 2) return 0;
  constexpr std::uint16_t kOptions[] = {0x0001, 0x0801, 0x0003, 0x0009, 0x1001, 0x0805, 0x000F, 0x0000};
  const std::uint16_t option = kOptions[(data[1] >> 5) & 7];
  const std::span<const std::uint8_t> bytes(data + 2, size - 2);
  const std::string_view text(reinterpret_cast<const char*>(bytes.data()), bytes.size());
  NdiTrackingReply reply;
  switch (data[0] % 5) {
    case 0:
      (void)decode_bx_reply(bytes, option, reply);
      break;
    case 1:
      (void)decode_tx_reply(text, option, reply);
      break;
    case 2:
      (void)decode_gx_reply(text, option);
      break;
    case 3:
      (void)decode_phsr_reply(text);
      break;
    default:
      (void)decode_phrq_reply(text);
      break;
  }
  return 0;
}
