#pragma once
/// Checks shared by the TX and BX codecs (private to the devices module).

#include <fmt/format.h>

#include "hybridtrack/devices/protocol/ndi_protocol.hpp"

namespace hybridtrack::devices::detail {

/// A handle report back to its defaults, keeping the capacity of its marker list.
inline void reset(NdiHandleReport& h) {
  h.handle = 0;
  h.status = NdiHandleStatus::Missing;
  h.has_pose = false;
  h.q = {1.0, 0.0, 0.0, 0.0};
  h.t_mm = {0.0, 0.0, 0.0};
  h.error = 0.0;
  h.port_status = 0;
  h.frame_number = 0;
  h.tool_info.reset();
  h.active_stray.reset();
  h.tool_markers.clear();
}

/// Fails on reply option bits the codecs do not know.
[[nodiscard]] inline Result<void> check_option(std::uint16_t option, std::string_view reply) {
  if ((option & ~ndi_reply_option::kSupported) != 0) {
    return fail(ErrorCode::Parse, fmt::format("{} reply option 0x{:04X} has bits 0x{:04X} that are not decoded here",
                                              reply, option, option & ~ndi_reply_option::kSupported));
  }
  return {};
}

/// Whether a stray active marker of this status carries a position: when valid (0x01), or out
/// of volume (0x08) with reply option 0x0800.
[[nodiscard]] constexpr bool active_stray_has_position(std::uint8_t status, std::uint16_t option) noexcept {
  return status == 0x01 || (status == 0x08 && (option & ndi_reply_option::kAllTransforms) != 0);
}

/// Whether a handle's status can be written for the option: TX writes Valid / Missing /
/// Disabled only with 0x0001, NotReported only without it, Unoccupied always; BX has a status
/// byte for Valid / Missing / Disabled only.
[[nodiscard]] inline Result<void> check_status_for_option(const NdiHandleReport& h, std::uint16_t option,
                                                          std::string_view where, bool binary) {
  const bool transforms = (option & ndi_reply_option::kTransforms) != 0;
  bool ok = true;
  switch (h.status) {
    case NdiHandleStatus::Valid:
    case NdiHandleStatus::Missing:
    case NdiHandleStatus::Disabled:
      ok = binary || transforms;
      break;
    case NdiHandleStatus::Unoccupied:
      ok = !binary;
      break;
    case NdiHandleStatus::NotReported:
      ok = !binary && !transforms;
      break;
  }
  if (!ok) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("{}: status '{}' cannot be written in a {} reply with option 0x{:04X}", where,
                            to_string(h.status), binary ? "BX" : "TX", option));
  }
  return {};
}

/// Option 0x0004 needs the stray's status, and a position exactly when the status has one.
[[nodiscard]] inline Result<void> check_active_stray(const NdiHandleReport& h, std::uint16_t option,
                                                     std::string_view where) {
  if (!h.active_stray) {
    return fail(ErrorCode::InvalidArgument, fmt::format("{}: reply option 0x0004 needs active_stray", where));
  }
  const bool needs_position = active_stray_has_position(h.active_stray->status, option);
  if (needs_position != h.active_stray->p_mm.has_value()) {
    return fail(ErrorCode::InvalidArgument, fmt::format("{}: active stray status 0x{:02X} {} a position", where,
                                                        h.active_stray->status, needs_position ? "needs" : "has no"));
  }
  return {};
}

}  // namespace hybridtrack::devices::detail
