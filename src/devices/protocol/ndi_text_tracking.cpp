// The text tracking replies of the Combined API: TX (decoded and encoded) and the older GX
// (decoded, reply option 0x0001).
#include <fmt/format.h>

#include <algorithm>

#include "hybridtrack/devices/protocol/ndi_fields.hpp"
#include "hybridtrack/devices/protocol/ndi_protocol.hpp"
#include "ndi_framing.hpp"
#include "ndi_tracking_common.hpp"

namespace hybridtrack::devices {
namespace {

namespace opt = ndi_reply_option;

constexpr std::size_t kQuaternionDigits = 5;   // x 1e-4
constexpr std::size_t kTranslationDigits = 6;  // x 0.01 mm
constexpr std::size_t kErrorDigits = 5;        // x 1e-4
constexpr std::size_t kMarkerDigits = 6;       // x 0.01 mm
constexpr double kQuaternionScale = 1e-4;
constexpr double kTranslationScale = 0.01;
constexpr double kErrorScale = 1e-4;
constexpr double kMarkerScale = 0.01;
constexpr std::string_view kMissingText = "MISSING";
constexpr std::string_view kDisabledText = "DISABLED";
constexpr std::string_view kUnoccupied = "UNOCCUPIED";

/// Where a field sits, for error messages built only when something fails.
struct Where {
  std::string_view reply;  ///< "TX", "GX"
  int handle = -1;         ///< -1: the reply itself

  [[nodiscard]] std::string prefix() const {
    return handle < 0 ? fmt::format("{} reply", reply) : fmt::format("{} handle {:02X}", reply, handle);
  }
};

/// Reads fixed-width fields from the front of a text.
class Cursor {
 public:
  explicit Cursor(std::string_view text) : text_(text) {}

  [[nodiscard]] bool at_end() const { return pos_ >= text_.size(); }
  [[nodiscard]] std::size_t pos() const { return pos_; }
  [[nodiscard]] std::string_view rest() const { return text_.substr(pos_); }
  [[nodiscard]] bool starts_with(std::string_view s) const { return rest().starts_with(s); }
  /// The next `n` characters (fewer at the end of the text), consumed.
  std::string_view take(std::size_t n) {
    const std::string_view out = text_.substr(pos_, n);
    pos_ += out.size();
    return out;
  }

 private:
  std::string_view text_;
  std::size_t pos_ = 0;
};

Result<std::uint32_t> hex_field(Cursor& c, std::size_t digits, std::string_view what, const Where& where) {
  const std::string_view field = c.take(digits);
  const std::optional<std::uint32_t> value = field.size() == digits ? detail::parse_hex(field) : std::nullopt;
  if (!value) {
    if (field.size() < digits) {
      return fail(ErrorCode::Parse, fmt::format("{}: reply ends in the {} field '{}' ({} of {} hex digits)",
                                                where.prefix(), what, detail::printable(field), field.size(), digits));
    }
    return fail(ErrorCode::Parse, fmt::format("{}: {} field '{}' is not {} hex digits", where.prefix(), what,
                                              detail::printable(field), digits));
  }
  return *value;
}

Result<double> decimal_field(Cursor& c, std::size_t digits, double scale, std::string_view what, const Where& where) {
  const std::string_view field = c.take(digits + 1);
  const std::optional<double> value = detail::parse_signed_decimal(field, digits, scale);
  if (!value) {
    if (field.size() < digits + 1) {
      return fail(ErrorCode::Parse, fmt::format("{}: reply ends in the {} field '{}' (sign + {} digits expected)",
                                                where.prefix(), what, detail::printable(field), digits));
    }
    return fail(ErrorCode::Parse,
                fmt::format("{}: {} field '{}' is not a number", where.prefix(), what, detail::printable(field)));
  }
  return *value;
}

/// q0 qx qy qz, tx ty tz, error: the 51 characters of a transformation.
Result<void> read_transform(Cursor& c, NdiHandleReport& h, const Where& where) {
  for (double& q : h.q) {
    const Result<double> v = decimal_field(c, kQuaternionDigits, kQuaternionScale, "quaternion", where);
    if (!v) return std::unexpected(v.error());
    q = *v;
  }
  for (double& t : h.t_mm) {
    const Result<double> v = decimal_field(c, kTranslationDigits, kTranslationScale, "translation", where);
    if (!v) return std::unexpected(v.error());
    t = *v;
  }
  const Result<double> e = decimal_field(c, kErrorDigits, kErrorScale, "error", where);
  if (!e) return std::unexpected(e.error());
  h.error = *e;
  h.has_pose = true;
  return {};
}

Result<void> read_position(Cursor& c, std::array<double, 3>& p_mm, const Where& where) {
  for (double& x : p_mm) {
    const Result<double> v = decimal_field(c, kMarkerDigits, kMarkerScale, "marker position", where);
    if (!v) return std::unexpected(v.error());
    x = *v;
  }
  return {};
}

/// Count (2 hex), out-of-volume flags (one hex digit per 4 markers, marker 0 in the low bit of
/// the last digit), positions: the layout of options 0x0008 and 0x1000.
Result<void> read_markers(Cursor& c, std::vector<NdiMarker>& markers, const Where& where) {
  const Result<std::uint32_t> count = hex_field(c, 2, "marker count", where);
  if (!count) return std::unexpected(count.error());
  markers.resize(*count);
  const std::size_t flag_digits = (*count + 3) / 4;
  const std::size_t flags_at = c.pos();
  std::string_view flags = c.take(flag_digits);
  if (flags.size() != flag_digits ||
      !std::all_of(flags.begin(), flags.end(), [](char x) { return detail::hex_digit(x) >= 0; })) {
    return fail(ErrorCode::Parse, fmt::format("{}: out-of-volume flags '{}' at offset {} are not {} hex digits",
                                              where.prefix(), detail::printable(flags), flags_at, flag_digits));
  }
  for (std::size_t m = 0; m < markers.size(); ++m) {
    const int digit = detail::hex_digit(flags[flag_digits - 1 - m / 4]);
    markers[m].out_of_volume = ((static_cast<unsigned>(digit) >> (m % 4)) & 1U) != 0;
    if (const Result<void> r = read_position(c, markers[m].p_mm, where); !r) return r;
  }
  return {};
}

Result<void> expect_line_feed(Cursor& c, const Where& where) {
  if (c.starts_with("\n")) {
    c.take(1);
    return {};
  }
  if (c.at_end()) {
    return fail(ErrorCode::Parse,
                fmt::format("{}: reply ends where the line feed should end the entry", where.prefix()));
  }
  return fail(ErrorCode::Parse, fmt::format("{}: '{}' where the line feed should end the entry", where.prefix(),
                                            detail::printable(c.rest(), 16)));
}

Result<void> read_tx_handle(Cursor& c, std::uint16_t option, NdiHandleReport& h) {
  Where where{"TX", -1};
  const Result<std::uint32_t> handle = hex_field(c, 2, "handle", where);
  if (!handle) return std::unexpected(handle.error());
  h.handle = static_cast<std::uint8_t>(*handle);
  where.handle = h.handle;
  if (c.starts_with(kUnoccupied)) {
    c.take(kUnoccupied.size());
    h.status = NdiHandleStatus::Unoccupied;
    return expect_line_feed(c, where);
  }
  if ((option & opt::kTransforms) != 0) {
    if (c.starts_with(kDisabledText)) {
      c.take(kDisabledText.size());
      h.status = NdiHandleStatus::Disabled;
      return expect_line_feed(c, where);
    }
    if (c.starts_with(kMissingText)) {
      c.take(kMissingText.size());
      h.status = NdiHandleStatus::Missing;
    } else {
      if (const Result<void> r = read_transform(c, h, where); !r) return r;
      h.status = NdiHandleStatus::Valid;
    }
    const Result<std::uint32_t> port = hex_field(c, 8, "port status", where);
    if (!port) return std::unexpected(port.error());
    const Result<std::uint32_t> frame = hex_field(c, 8, "frame number", where);
    if (!frame) return std::unexpected(frame.error());
    h.port_status = *port;
    h.frame_number = *frame;
  } else {
    h.status = NdiHandleStatus::NotReported;
  }
  if ((option & opt::kToolInfo) != 0) {
    const Result<std::uint32_t> tool = hex_field(c, 2, "tool information", where);
    if (!tool) return std::unexpected(tool.error());
    NdiToolInfo info;
    info.tool = static_cast<std::uint8_t>(*tool);
    for (std::size_t k = info.markers.size(); k-- > 0;) {
      const Result<std::uint32_t> marker = hex_field(c, 1, "marker information", where);
      if (!marker) return std::unexpected(marker.error());
      info.markers[k] = static_cast<std::uint8_t>(*marker);
    }
    h.tool_info = info;
  }
  if ((option & opt::kActiveStray) != 0) {
    const Result<std::uint32_t> status = hex_field(c, 2, "active stray status", where);
    if (!status) return std::unexpected(status.error());
    NdiActiveStray stray;
    stray.status = static_cast<std::uint8_t>(*status);
    if (detail::active_stray_has_position(stray.status, option)) {
      std::array<double, 3> p{};
      if (const Result<void> r = read_position(c, p, where); !r) return r;
      stray.p_mm = p;
    }
    h.active_stray = stray;
  }
  if ((option & opt::kToolMarkers) != 0) {
    if (const Result<void> r = read_markers(c, h.tool_markers, where); !r) return r;
  }
  return expect_line_feed(c, where);
}

// ---- encoding

Result<void> put_decimal(std::string& out, double value, std::size_t digits, double scale, std::string_view what,
                         std::string_view unit, const Where& where) {
  if (!detail::append_signed_decimal(out, value, digits, scale)) {
    return fail(ErrorCode::InvalidArgument, fmt::format("{}: {} {}{} does not fit sign + {} digits x {}",
                                                        where.prefix(), what, value, unit, digits, scale));
  }
  return {};
}

Result<void> put_position(std::string& out, const std::array<double, 3>& p, const Where& where) {
  for (const double x : p) {
    if (const Result<void> r = put_decimal(out, x, kMarkerDigits, kMarkerScale, "marker position", " mm", where); !r) {
      return r;
    }
  }
  return {};
}

Result<void> put_markers(std::string& out, const std::vector<NdiMarker>& markers, const Where& where) {
  if (markers.size() > 255) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("{}: {} markers do not fit the 2-hex-digit count", where.prefix(), markers.size()));
  }
  detail::append_hex(out, static_cast<std::uint32_t>(markers.size()), 2);
  const std::size_t flag_digits = (markers.size() + 3) / 4;
  for (std::size_t d = flag_digits; d-- > 0;) {
    std::uint32_t digit = 0;
    for (std::size_t bit = 0; bit < 4; ++bit) {
      const std::size_t m = d * 4 + bit;
      if (m < markers.size() && markers[m].out_of_volume) digit |= 1U << bit;
    }
    detail::append_hex(out, digit, 1);
  }
  for (const NdiMarker& marker : markers) {
    if (const Result<void> r = put_position(out, marker.p_mm, where); !r) return r;
  }
  return {};
}

Result<void> put_tx_handle(std::string& out, const NdiHandleReport& h, std::uint16_t option) {
  const Where where{"TX", h.handle};
  detail::append_hex(out, h.handle, 2);
  if (const Result<void> r = detail::check_status_for_option(h, option, where.prefix(), false); !r) return r;
  if (h.status == NdiHandleStatus::Unoccupied) {
    out.append(kUnoccupied);
    out.push_back('\n');
    return {};
  }
  if ((option & opt::kTransforms) != 0) {
    if (h.status == NdiHandleStatus::Disabled) {
      out.append(kDisabledText);
      out.push_back('\n');
      return {};
    }
    if (h.status == NdiHandleStatus::Missing) {
      out.append(kMissingText);
    } else {
      for (const double q : h.q) {
        if (const Result<void> r = put_decimal(out, q, kQuaternionDigits, kQuaternionScale, "quaternion", "", where);
            !r) {
          return r;
        }
      }
      for (const double t : h.t_mm) {
        if (const Result<void> r =
                put_decimal(out, t, kTranslationDigits, kTranslationScale, "translation", " mm", where);
            !r) {
          return r;
        }
      }
      if (const Result<void> r = put_decimal(out, h.error, kErrorDigits, kErrorScale, "error", "", where); !r) {
        return r;
      }
    }
    detail::append_hex(out, h.port_status, 8);
    detail::append_hex(out, h.frame_number, 8);
  }
  if ((option & opt::kToolInfo) != 0) {
    if (!h.tool_info) {
      return fail(ErrorCode::InvalidArgument, fmt::format("{}: reply option 0x0002 needs tool_info", where.prefix()));
    }
    detail::append_hex(out, h.tool_info->tool, 2);
    for (std::size_t k = h.tool_info->markers.size(); k-- > 0;) detail::append_hex(out, h.tool_info->markers[k], 1);
  }
  if ((option & opt::kActiveStray) != 0) {
    if (const Result<void> r = detail::check_active_stray(h, option, where.prefix()); !r) return r;
    detail::append_hex(out, h.active_stray->status, 2);
    if (h.active_stray->p_mm) {
      if (const Result<void> r = put_position(out, *h.active_stray->p_mm, where); !r) return r;
    }
  }
  if ((option & opt::kToolMarkers) != 0) {
    if (const Result<void> r = put_markers(out, h.tool_markers, where); !r) return r;
  }
  out.push_back('\n');
  return {};
}

}  // namespace

std::string_view to_string(NdiHandleStatus status) noexcept {
  switch (status) {
    case NdiHandleStatus::Valid:
      return "valid";
    case NdiHandleStatus::Missing:
      return "missing";
    case NdiHandleStatus::Disabled:
      return "disabled";
    case NdiHandleStatus::Unoccupied:
      return "unoccupied";
    case NdiHandleStatus::NotReported:
      return "not reported";
  }
  return "unknown";
}

Result<void> decode_tx_reply(std::string_view text, std::uint16_t reply_option, NdiTrackingReply& out) {
  out.handles.clear();
  out.passive_strays.clear();
  out.system_status = 0;
  if (const Result<void> r = detail::check_option(reply_option, "TX"); !r) return r;
  const Result<detail::ReplyView> reply = detail::frame_reply(text);
  if (!reply) return std::unexpected(reply.error().with_context("TX reply"));
  if (reply->kind != NdiReplyKind::Data) {
    return std::unexpected(detail::reply_error(reply->kind, reply->code, reply->body).with_context("TX reply"));
  }
  const Where where{"TX", -1};
  Cursor c(reply->body);
  const Result<std::uint32_t> count = hex_field(c, 2, "handle count", where);
  if (!count) return std::unexpected(count.error());
  out.handles.resize(*count);
  for (NdiHandleReport& h : out.handles) {
    detail::reset(h);
    if (const Result<void> r = read_tx_handle(c, reply_option, h); !r) {
      out.handles.clear();
      return r;
    }
  }
  if ((reply_option & opt::kPassiveStrays) != 0) {
    if (const Result<void> r = read_markers(c, out.passive_strays, Where{"TX passive strays", -1}); !r) {
      out.handles.clear();
      return r;
    }
  }
  const Result<std::uint32_t> system = hex_field(c, 4, "system status", where);
  if (!system || !c.at_end()) {
    out.handles.clear();
    if (!system) return std::unexpected(system.error());
    return fail(ErrorCode::Parse, fmt::format("TX reply: '{}' after the system status", detail::printable(c.rest())));
  }
  out.system_status = static_cast<std::uint16_t>(*system);
  return {};
}

Result<NdiTrackingReply> decode_tx_reply(std::string_view text, std::uint16_t reply_option) {
  NdiTrackingReply out;
  if (const Result<void> r = decode_tx_reply(text, reply_option, out); !r) return std::unexpected(r.error());
  return out;
}

Result<std::string> encode_tx_reply(const NdiTrackingReply& reply, std::uint16_t reply_option) {
  if (const Result<void> r = detail::check_option(reply_option, "TX"); !r) return std::unexpected(r.error());
  if (reply.handles.size() > 255) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("TX reply: {} handles do not fit the 2-hex-digit count", reply.handles.size()));
  }
  std::string body;
  detail::append_hex(body, static_cast<std::uint32_t>(reply.handles.size()), 2);
  for (const NdiHandleReport& h : reply.handles) {
    if (const Result<void> r = put_tx_handle(body, h, reply_option); !r) return std::unexpected(r.error());
  }
  if ((reply_option & opt::kPassiveStrays) != 0) {
    if (const Result<void> r = put_markers(body, reply.passive_strays, Where{"TX passive strays", -1}); !r) {
      return std::unexpected(r.error());
    }
  }
  detail::append_hex(body, reply.system_status, 4);
  return format_ndi_reply(body);
}

Result<NdiTrackingReply> decode_gx_reply(std::string_view text, std::uint16_t reply_option) {
  if (reply_option != opt::kTransforms) {
    return fail(ErrorCode::Parse,
                fmt::format("GX reply option 0x{:04X} is not decoded (only 0x0001, the default)", reply_option));
  }
  const Result<detail::ReplyView> reply = detail::frame_reply(text);
  if (!reply) return std::unexpected(reply.error().with_context("GX reply"));
  if (reply->kind != NdiReplyKind::Data) {
    return std::unexpected(detail::reply_error(reply->kind, reply->code, reply->body).with_context("GX reply"));
  }
  NdiTrackingReply out;
  out.handles.resize(3);
  Cursor c(reply->body);
  for (std::size_t port = 0; port < 3; ++port) {
    NdiHandleReport& h = out.handles[port];
    h.handle = static_cast<std::uint8_t>(port + 1);
    const Where where{"GX", h.handle};
    if (c.starts_with(kMissingText)) {
      c.take(kMissingText.size());
      h.status = NdiHandleStatus::Missing;
    } else if (c.starts_with(kDisabledText)) {
      c.take(kDisabledText.size());
      h.status = NdiHandleStatus::Disabled;
    } else if (c.starts_with(kUnoccupied)) {
      c.take(kUnoccupied.size());
      h.status = NdiHandleStatus::Unoccupied;
    } else {
      if (const Result<void> r = read_transform(c, h, where); !r) return std::unexpected(r.error());
      h.status = NdiHandleStatus::Valid;
    }
    if (const Result<void> r = expect_line_feed(c, where); !r) return std::unexpected(r.error());
  }
  const Where where{"GX", -1};
  const Result<std::uint32_t> status = hex_field(c, 8, "status", where);
  if (!status) return std::unexpected(status.error());
  out.system_status = static_cast<std::uint16_t>(*status >> 24U);
  for (std::size_t port = 0; port < 3; ++port) {
    out.handles[port].port_status = (*status >> (8U * port)) & 0xFFU;
  }
  if (c.starts_with("\n")) c.take(1);
  if (!c.at_end()) {
    return fail(ErrorCode::Parse, fmt::format("GX reply: '{}' after the status", detail::printable(c.rest())));
  }
  return out;
}

}  // namespace hybridtrack::devices
