// Text replies of the Combined API: framing (CRC + CR), OKAY / RESET / ERRORxx / WARNINGxx,
// where a reply ends in a byte stream, and the handle replies PHSR and PHRQ.
#include <fmt/format.h>

#include <array>

#include "hybridtrack/devices/protocol/ndi_fields.hpp"
#include "hybridtrack/devices/protocol/ndi_protocol.hpp"
#include "ndi_framing.hpp"

namespace hybridtrack::devices {
namespace {

/// ERRORxx descriptions, index = code - 1 (codes 0x01..0x25).
constexpr std::array<std::string_view, 0x25> kErrorDescriptions{
    "invalid command",                                                                    // 01
    "command too long",                                                                   // 02
    "command too short",                                                                  // 03
    "invalid CRC calculated for command",                                                 // 04
    "time-out on command execution",                                                      // 05
    "unable to set up new communication parameters",                                      // 06
    "incorrect number of command parameters",                                             // 07
    "invalid port handle selected",                                                       // 08
    "invalid tracking priority selected (must be S, D or B)",                             // 09
    "invalid LED selected",                                                               // 0A
    "invalid LED state selected (must be B, F or S)",                                     // 0B
    "command is invalid while in the current mode",                                       // 0C
    "no tool assigned to the selected port handle",                                       // 0D
    "selected port handle not initialised",                                               // 0E
    "selected port handle not enabled",                                                   // 0F
    "system not initialised",                                                             // 10
    "unable to stop tracking",                                                            // 11
    "unable to start tracking",                                                           // 12
    "unable to initialise the tool in its port",                                          // 13
    "invalid position sensor or field generator characterisation parameters",             // 14
    "unable to initialise the measurement system",                                        // 15
    "unable to start diagnostic mode",                                                    // 16
    "unable to stop diagnostic mode",                                                     // 17
    "unable to determine environmental infrared or magnetic interference",                // 18
    "unable to read the firmware version",                                                // 19
    "internal measurement system error",                                                  // 1A
    "unable to initialise for environmental infrared diagnostics",                        // 1B
    "unable to set the marker firing signature",                                          // 1C
    "unable to search for SROM IDs",                                                      // 1D
    "unable to read SROM data",                                                           // 1E
    "unable to write SROM data",                                                          // 1F
    "unable to select SROM",                                                              // 20
    "unable to perform the tool current test",                                            // 21
    "no camera parameters of the selected volume for the wavelength of an enabled tool",  // 22
    "command parameter out of range",                                                     // 23
    "unable to select parameters by volume",                                              // 24
    "unable to determine the supported features",                                         // 25
};

/// A reply framed and not an ERRORxx (whose error it returns), for the reply of `command`.
Result<NdiReply> data_reply(std::string_view text, std::string_view command) {
  Result<NdiReply> reply = parse_ndi_reply(text);
  if (!reply) return std::unexpected(reply.error().with_context(fmt::format("{} reply", command)));
  if (reply->kind != NdiReplyKind::Data) {
    return std::unexpected(ndi_reply_error(*reply).with_context(fmt::format("{} reply", command)));
  }
  return reply;
}

}  // namespace

Result<detail::ReplyView> detail::frame_reply(std::string_view text) {
  if (text.empty() || text.back() != '\r') {
    return fail(ErrorCode::Parse, fmt::format("reply '{}' does not end with CR", detail::printable(text)));
  }
  const std::string_view framed = text.substr(0, text.size() - 1);
  if (framed.size() < 4) {
    return fail(ErrorCode::Parse, fmt::format("reply '{}' is shorter than its 4-digit CRC", detail::printable(framed)));
  }
  const std::string_view body = framed.substr(0, framed.size() - 4);
  const std::string_view crc_text = framed.substr(framed.size() - 4);
  for (std::size_t k = 0; k < framed.size(); ++k) {
    const auto u = static_cast<unsigned char>(framed[k]);
    if ((u < 0x20 && u != '\n') || u > 0x7E) {
      return fail(ErrorCode::Parse,
                  fmt::format("reply '{}' holds byte 0x{:02X} at offset {}", detail::printable(framed), u, k));
    }
  }
  const std::optional<std::uint32_t> crc = detail::parse_hex(crc_text);
  if (!crc) {
    return fail(ErrorCode::Parse, fmt::format("reply CRC '{}' is not 4 hex digits (body '{}')",
                                              detail::printable(crc_text), detail::printable(body)));
  }
  const std::uint16_t computed = ndi_crc16(body);
  if (*crc != computed) {
    return fail(ErrorCode::Parse, fmt::format("reply CRC 0x{:04X} != computed 0x{:04X} (body '{}')", *crc, computed,
                                              detail::printable(body)));
  }
  ReplyView reply;
  reply.body = body;
  reply.crc = computed;
  const auto coded = [&](std::string_view prefix) -> std::optional<std::uint8_t> {
    if (body.size() != prefix.size() + 2 || !body.starts_with(prefix)) return std::nullopt;
    const std::optional<std::uint32_t> code = detail::parse_hex(body.substr(prefix.size()));
    if (!code) return std::nullopt;
    return static_cast<std::uint8_t>(*code);
  };
  if (body == "OKAY") {
    reply.kind = NdiReplyKind::Okay;
  } else if (body == "RESET") {
    reply.kind = NdiReplyKind::Reset;
  } else if (const std::optional<std::uint8_t> error = coded("ERROR")) {
    reply.kind = NdiReplyKind::Error;
    reply.code = *error;
  } else if (const std::optional<std::uint8_t> warning = coded("WARNING")) {
    reply.kind = NdiReplyKind::Warning;
    reply.code = *warning;
  }
  return reply;
}

Result<NdiReply> parse_ndi_reply(std::string_view text) {
  const Result<detail::ReplyView> view = detail::frame_reply(text);
  if (!view) return std::unexpected(view.error());
  return NdiReply{view->kind, std::string(view->body), view->code, view->crc};
}

std::string format_ndi_reply(std::string_view body) {
  std::string out(body);
  detail::append_hex(out, ndi_crc16(body), 4);
  out.push_back('\r');
  return out;
}

std::string_view ndi_error_description(std::uint8_t code) noexcept {
  if (code >= 1 && code <= kErrorDescriptions.size()) return kErrorDescriptions[code - 1U];
  return "unknown error code";
}

Error detail::reply_error(NdiReplyKind kind, std::uint8_t code, std::string_view body) {
  switch (kind) {
    case NdiReplyKind::Error:
      return Error{ErrorCode::Parse, fmt::format("device replied ERROR{:02X} ({})", code, ndi_error_description(code))};
    case NdiReplyKind::Reset:
      return Error{ErrorCode::Parse, "device replied RESET: it was reset (power-up or serial break)"};
    case NdiReplyKind::Okay:
      return Error{ErrorCode::Parse, "device replied OKAY where data was expected"};
    case NdiReplyKind::Warning:
      return Error{ErrorCode::Parse, fmt::format("device replied WARNING{:02X} where data was expected", code)};
    case NdiReplyKind::Data:
      break;
  }
  return Error{ErrorCode::Parse, fmt::format("device replied '{}' where OKAY was expected", detail::printable(body))};
}

Error ndi_reply_error(const NdiReply& reply) {
  return detail::reply_error(reply.kind, reply.code, reply.body);
}

Result<void> expect_ndi_okay(std::string_view text) {
  const Result<NdiReply> reply = parse_ndi_reply(text);
  if (!reply) return std::unexpected(reply.error());
  if (reply->kind == NdiReplyKind::Okay || reply->kind == NdiReplyKind::Warning) return {};
  return std::unexpected(ndi_reply_error(*reply));
}

Result<std::optional<std::size_t>> ndi_reply_extent(std::span<const std::uint8_t> stream) {
  if (stream.empty()) return std::optional<std::size_t>{};
  const bool binary_start = stream[0] == ndi_binary_start::kBx || stream[0] == ndi_binary_start::kBx2;
  if (binary_start && stream.size() < 2) return std::optional<std::size_t>{};
  if (binary_start && stream[1] == ndi_binary_start::kSecond) {
    if (stream[0] == ndi_binary_start::kBx2) {
      return fail(ErrorCode::Parse, "BX2 reply (start 0xA5C8): its framing is not decoded here");
    }
    if (stream.size() < 6) return std::optional<std::size_t>{};
    const auto length = static_cast<std::uint16_t>(stream[2] | (stream[3] << 8U));
    const auto header_crc = static_cast<std::uint16_t>(stream[4] | (stream[5] << 8U));
    const std::uint16_t computed = ndi_crc16(stream.first(4));
    if (header_crc != computed) {
      return fail(ErrorCode::Parse, fmt::format("BX header CRC 0x{:04x} != computed 0x{:04x}", header_crc, computed));
    }
    const std::size_t total = std::size_t{length} + 8;
    if (stream.size() < total) return std::optional<std::size_t>{};
    return std::optional<std::size_t>{total};
  }
  for (std::size_t k = 0; k < stream.size(); ++k) {
    if (stream[k] == '\r') return std::optional<std::size_t>{k + 1};
  }
  return std::optional<std::size_t>{};
}

Result<std::vector<NdiHandleInfo>> decode_phsr_reply(std::string_view text) {
  const Result<NdiReply> reply = data_reply(text, "PHSR");
  if (!reply) return std::unexpected(reply.error());
  const std::string_view body = reply->body;
  const std::optional<std::uint32_t> count = body.size() >= 2 ? detail::parse_hex(body.substr(0, 2)) : std::nullopt;
  if (!count) {
    return fail(ErrorCode::Parse,
                fmt::format("PHSR reply '{}': handle count is not 2 hex digits", detail::printable(body)));
  }
  if (body.size() != 2 + 5 * std::size_t{*count}) {
    return fail(ErrorCode::Parse, fmt::format("PHSR reply '{}': {} characters for {} handles, expected {}",
                                              detail::printable(body), body.size(), *count, 2 + 5 * *count));
  }
  std::vector<NdiHandleInfo> handles;
  handles.reserve(*count);
  for (std::size_t k = 0; k < *count; ++k) {
    const std::string_view entry = body.substr(2 + 5 * k, 5);
    const std::optional<std::uint32_t> handle = detail::parse_hex(entry.substr(0, 2));
    const std::optional<std::uint32_t> status = detail::parse_hex(entry.substr(2, 3));
    if (!handle || !status) {
      return fail(ErrorCode::Parse,
                  fmt::format("PHSR reply entry {} '{}' is not 2 + 3 hex digits", k, detail::printable(entry)));
    }
    handles.push_back({static_cast<std::uint8_t>(*handle), static_cast<std::uint16_t>(*status)});
  }
  return handles;
}

Result<std::uint8_t> decode_phrq_reply(std::string_view text) {
  const Result<NdiReply> reply = data_reply(text, "PHRQ");
  if (!reply) return std::unexpected(reply.error());
  const std::optional<std::uint32_t> handle = reply->body.size() == 2 ? detail::parse_hex(reply->body) : std::nullopt;
  if (!handle) {
    return fail(ErrorCode::Parse,
                fmt::format("PHRQ reply '{}' is not a 2-hex-digit handle", detail::printable(reply->body)));
  }
  return static_cast<std::uint8_t>(*handle);
}

}  // namespace hybridtrack::devices
