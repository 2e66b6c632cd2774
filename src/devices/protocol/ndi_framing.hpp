#pragma once
/// Text reply framing without copying the body (private to the devices module): the decoders
/// of tracking replies use it so that decoding into a reused reply does not allocate.

#include <cstdint>
#include <string_view>

#include "hybridtrack/devices/protocol/ndi_protocol.hpp"

namespace hybridtrack::devices::detail {

/// A framed reply whose body points into the text it was read from.
struct ReplyView {
  NdiReplyKind kind = NdiReplyKind::Data;
  std::string_view body;
  std::uint8_t code = 0;
  std::uint16_t crc = 0;
};

/// `parse_ndi_reply` without the copy.
[[nodiscard]] Result<ReplyView> frame_reply(std::string_view text);

/// `ndi_reply_error` for a reply of this kind, code and body.
[[nodiscard]] Error reply_error(NdiReplyKind kind, std::uint8_t code, std::string_view body);

}  // namespace hybridtrack::devices::detail
