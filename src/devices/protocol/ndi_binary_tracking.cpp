// The binary BX reply of the Combined API, decoded and encoded (little-endian throughout).
#include <fmt/format.h>

#include <bit>
#include <limits>

#include "hybridtrack/devices/protocol/ndi_fields.hpp"
#include "hybridtrack/devices/protocol/ndi_protocol.hpp"
#include "ndi_tracking_common.hpp"

namespace hybridtrack::devices {
namespace {

namespace opt = ndi_reply_option;

constexpr std::size_t kHeaderBytes = 6;
constexpr std::uint8_t kValid = 0x01;
constexpr std::uint8_t kMissing = 0x02;
constexpr std::uint8_t kDisabled = 0x04;
constexpr std::size_t kMarkerInfoBytes = 10;

static_assert(sizeof(float) == 4 && std::numeric_limits<float>::is_iec559, "BX floats are IEEE-754 binary32");

std::string where_text(int handle) {
  return handle < 0 ? std::string("BX reply") : fmt::format("BX handle {:02X}", handle);
}

/// Reads little-endian fields from the body, failing with the field's name at its end.
class BodyReader {
 public:
  explicit BodyReader(std::span<const std::uint8_t> body) : body_(body) {}

  [[nodiscard]] std::size_t pos() const { return pos_; }
  [[nodiscard]] std::size_t left() const { return body_.size() - pos_; }
  void set_handle(int handle) { handle_ = handle; }

  Result<std::uint32_t> uint(std::size_t bytes, std::string_view what) {
    if (left() < bytes) return truncated(bytes, what);
    std::uint32_t value = 0;
    for (std::size_t k = 0; k < bytes; ++k) value |= std::uint32_t{body_[pos_ + k]} << (8U * k);
    pos_ += bytes;
    return value;
  }

  Result<double> f32(std::string_view what) {
    const Result<std::uint32_t> bits = uint(4, what);
    if (!bits) return std::unexpected(bits.error());
    return static_cast<double>(std::bit_cast<float>(*bits));
  }

  Result<std::span<const std::uint8_t>> bytes(std::size_t n, std::string_view what) {
    if (left() < n) return truncated(n, what);
    const std::span<const std::uint8_t> out = body_.subspan(pos_, n);
    pos_ += n;
    return out;
  }

 private:
  std::unexpected<Error> truncated(std::size_t bytes, std::string_view what) const {
    return fail(ErrorCode::Parse, fmt::format("{}: the {} needs {} bytes, {} left at byte {} of the {}-byte body",
                                              where_text(handle_), what, bytes, left(), pos_, body_.size()));
  }

  std::span<const std::uint8_t> body_;
  std::size_t pos_ = 0;
  int handle_ = -1;
};

Result<void> read_position(BodyReader& r, std::array<double, 3>& p_mm, std::string_view what) {
  for (double& x : p_mm) {
    const Result<double> v = r.f32(what);
    if (!v) return std::unexpected(v.error());
    x = *v;
  }
  return {};
}

/// Count (u8), out-of-volume bits (one byte per 8 markers, marker 0 in the low bit of the last
/// byte), positions (3 floats each): the layout of options 0x0008 and 0x1000.
Result<void> read_markers(BodyReader& r, std::vector<NdiMarker>& markers) {
  const Result<std::uint32_t> count = r.uint(1, "marker count");
  if (!count) return std::unexpected(count.error());
  markers.resize(*count);
  const std::size_t flag_bytes = (*count + 7) / 8;
  const Result<std::span<const std::uint8_t>> flags = r.bytes(flag_bytes, "out-of-volume flags");
  if (!flags) return std::unexpected(flags.error());
  for (std::size_t m = 0; m < markers.size(); ++m) {
    markers[m].out_of_volume = (((*flags)[flag_bytes - 1 - m / 8] >> (m % 8)) & 1U) != 0;
    if (const Result<void> p = read_position(r, markers[m].p_mm, "marker position"); !p) return p;
  }
  return {};
}

Result<void> read_handle(BodyReader& r, std::uint16_t option, NdiHandleReport& h) {
  const Result<std::uint32_t> handle = r.uint(1, "handle");
  if (!handle) return std::unexpected(handle.error());
  h.handle = static_cast<std::uint8_t>(*handle);
  r.set_handle(h.handle);
  const Result<std::uint32_t> status = r.uint(1, "handle status");
  if (!status) return std::unexpected(status.error());
  switch (*status) {
    case kValid:
      h.status = NdiHandleStatus::Valid;
      break;
    case kMissing:
      h.status = NdiHandleStatus::Missing;
      break;
    case kDisabled:
      h.status = NdiHandleStatus::Disabled;
      return {};
    default:
      return fail(ErrorCode::Parse,
                  fmt::format("BX handle {:02X}: status 0x{:02X} is none of valid 0x01, missing 0x02, disabled 0x04",
                              h.handle, *status));
  }
  if ((option & opt::kTransforms) != 0) {
    if (h.status == NdiHandleStatus::Valid) {
      for (double& q : h.q) {
        const Result<double> v = r.f32("quaternion");
        if (!v) return std::unexpected(v.error());
        q = *v;
      }
      if (const Result<void> p = read_position(r, h.t_mm, "translation"); !p) return p;
      const Result<double> e = r.f32("error");
      if (!e) return std::unexpected(e.error());
      h.error = *e;
      h.has_pose = true;
    }
    const Result<std::uint32_t> port = r.uint(4, "port status");
    if (!port) return std::unexpected(port.error());
    const Result<std::uint32_t> frame = r.uint(4, "frame number");
    if (!frame) return std::unexpected(frame.error());
    h.port_status = *port;
    h.frame_number = *frame;
  }
  if ((option & opt::kToolInfo) != 0) {
    const Result<std::uint32_t> tool = r.uint(1, "tool information");
    if (!tool) return std::unexpected(tool.error());
    const Result<std::span<const std::uint8_t>> bytes = r.bytes(kMarkerInfoBytes, "marker information");
    if (!bytes) return std::unexpected(bytes.error());
    NdiToolInfo info;
    info.tool = static_cast<std::uint8_t>(*tool);
    for (std::size_t j = 0; j < kMarkerInfoBytes; ++j) {
      const std::size_t low = 2 * (kMarkerInfoBytes - 1 - j);  // marker A is the low nibble of the last byte
      info.markers[low] = static_cast<std::uint8_t>((*bytes)[j] & 0x0FU);
      info.markers[low + 1] = static_cast<std::uint8_t>((*bytes)[j] >> 4U);
    }
    h.tool_info = info;
  }
  if ((option & opt::kActiveStray) != 0) {
    const Result<std::uint32_t> stray_status = r.uint(1, "active stray status");
    if (!stray_status) return std::unexpected(stray_status.error());
    NdiActiveStray stray;
    stray.status = static_cast<std::uint8_t>(*stray_status);
    if (detail::active_stray_has_position(stray.status, option)) {
      std::array<double, 3> p{};
      if (const Result<void> pr = read_position(r, p, "active stray position"); !pr) return pr;
      stray.p_mm = p;
    }
    h.active_stray = stray;
  }
  if ((option & opt::kToolMarkers) != 0) return read_markers(r, h.tool_markers);
  return {};
}

Result<void> decode_body(std::span<const std::uint8_t> body, std::uint16_t option, NdiTrackingReply& out) {
  BodyReader r(body);
  const Result<std::uint32_t> count = r.uint(1, "handle count");
  if (!count) return std::unexpected(count.error());
  out.handles.resize(*count);
  for (NdiHandleReport& h : out.handles) {
    detail::reset(h);
    if (const Result<void> hr = read_handle(r, option, h); !hr) return hr;
  }
  r.set_handle(-1);
  if ((option & opt::kPassiveStrays) != 0) {
    if (const Result<void> sr = read_markers(r, out.passive_strays); !sr) return sr;
  }
  const Result<std::uint32_t> system = r.uint(2, "system status");
  if (!system) return std::unexpected(system.error());
  if (r.left() != 0) {
    return fail(ErrorCode::Parse, fmt::format("BX reply: {} bytes of the {}-byte body left after the system status",
                                              r.left(), body.size()));
  }
  out.system_status = static_cast<std::uint16_t>(*system);
  return {};
}

/// Why bytes that do not start with C4 A5 are no BX frame (an ERRORxx reply, most often).
Error not_a_frame(std::span<const std::uint8_t> frame) {
  const std::string_view text = detail::as_text(frame.data(), frame.size());
  if (frame.size() >= 2 && frame[0] == ndi_binary_start::kBx2 && frame[1] == ndi_binary_start::kSecond) {
    return Error{ErrorCode::Parse, "BX reply: a BX2 frame (start 0xA5C8), which is not decoded here"};
  }
  if (!text.empty() && text.back() == '\r') {
    const Result<NdiReply> reply = parse_ndi_reply(text);
    if (reply && reply->kind != NdiReplyKind::Data) return ndi_reply_error(*reply).with_context("BX reply");
    if (reply) {
      return Error{ErrorCode::Parse,
                   fmt::format("BX reply is the text '{}', not a binary frame", detail::printable(reply->body))};
    }
  }
  return Error{ErrorCode::Parse, fmt::format("BX reply starts with '{}', not the start bytes C4 A5 (0xA5C4)",
                                             detail::printable(text.substr(0, 8)))};
}

void put_u(std::vector<std::uint8_t>& out, std::uint32_t value, std::size_t bytes) {
  for (std::size_t k = 0; k < bytes; ++k) out.push_back(static_cast<std::uint8_t>(value >> (8U * k)));
}

void put_f32(std::vector<std::uint8_t>& out, double value) {
  put_u(out, std::bit_cast<std::uint32_t>(static_cast<float>(value)), 4);
}

Result<void> put_markers(std::vector<std::uint8_t>& out, const std::vector<NdiMarker>& markers,
                         std::string_view where) {
  if (markers.size() > 255) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("{}: {} markers do not fit the u8 count", where, markers.size()));
  }
  put_u(out, static_cast<std::uint32_t>(markers.size()), 1);
  const std::size_t flag_bytes = (markers.size() + 7) / 8;
  for (std::size_t b = flag_bytes; b-- > 0;) {
    std::uint32_t byte = 0;
    for (std::size_t bit = 0; bit < 8; ++bit) {
      const std::size_t m = b * 8 + bit;
      if (m < markers.size() && markers[m].out_of_volume) byte |= 1U << bit;
    }
    put_u(out, byte, 1);
  }
  for (const NdiMarker& marker : markers) {
    for (const double x : marker.p_mm) put_f32(out, x);
  }
  return {};
}

Result<void> put_handle(std::vector<std::uint8_t>& out, const NdiHandleReport& h, std::uint16_t option) {
  const std::string where = where_text(h.handle);
  if (const Result<void> r = detail::check_status_for_option(h, option, where, true); !r) return r;
  put_u(out, h.handle, 1);
  const std::uint8_t status = h.status == NdiHandleStatus::Valid     ? kValid
                              : h.status == NdiHandleStatus::Missing ? kMissing
                                                                     : kDisabled;
  put_u(out, status, 1);
  if (status == kDisabled) return {};
  if ((option & opt::kTransforms) != 0) {
    if (status == kValid) {
      for (const double q : h.q) put_f32(out, q);
      for (const double t : h.t_mm) put_f32(out, t);
      put_f32(out, h.error);
    }
    put_u(out, h.port_status, 4);
    put_u(out, h.frame_number, 4);
  }
  if ((option & opt::kToolInfo) != 0) {
    if (!h.tool_info) {
      return fail(ErrorCode::InvalidArgument, fmt::format("{}: reply option 0x0002 needs tool_info", where));
    }
    put_u(out, h.tool_info->tool, 1);
    for (std::size_t j = 0; j < kMarkerInfoBytes; ++j) {
      const std::size_t low = 2 * (kMarkerInfoBytes - 1 - j);
      put_u(out, (h.tool_info->markers[low] & 0x0FU) | ((h.tool_info->markers[low + 1] & 0x0FU) << 4U), 1);
    }
  }
  if ((option & opt::kActiveStray) != 0) {
    if (const Result<void> r = detail::check_active_stray(h, option, where); !r) return r;
    put_u(out, h.active_stray->status, 1);
    if (h.active_stray->p_mm) {
      for (const double x : *h.active_stray->p_mm) put_f32(out, x);
    }
  }
  if ((option & opt::kToolMarkers) != 0) return put_markers(out, h.tool_markers, where);
  return {};
}

}  // namespace

Result<void> decode_bx_reply(std::span<const std::uint8_t> frame, std::uint16_t reply_option, NdiTrackingReply& out) {
  out.handles.clear();
  out.passive_strays.clear();
  out.system_status = 0;
  if (const Result<void> r = detail::check_option(reply_option, "BX"); !r) return r;
  if (frame.size() < 2 || frame[0] != ndi_binary_start::kBx || frame[1] != ndi_binary_start::kSecond)
    return std::unexpected(not_a_frame(frame));
  if (frame.size() < kHeaderBytes) {
    return fail(ErrorCode::Parse, fmt::format("BX reply is {} bytes, shorter than its 6-byte header", frame.size()));
  }
  const auto length = static_cast<std::uint16_t>(frame[2] | (frame[3] << 8U));
  const auto header_crc = static_cast<std::uint16_t>(frame[4] | (frame[5] << 8U));
  const std::uint16_t header_computed = ndi_crc16(frame.first(4));
  if (header_crc != header_computed) {
    return fail(ErrorCode::Parse,
                fmt::format("BX header CRC 0x{:04x} != computed 0x{:04x}", header_crc, header_computed));
  }
  const std::size_t total = std::size_t{length} + 8;
  if (frame.size() != total) {
    return fail(ErrorCode::Parse,
                fmt::format("BX reply has {} bytes; its header announces {} + 8 = {}", frame.size(), length, total));
  }
  const std::span<const std::uint8_t> body = frame.subspan(kHeaderBytes, length);
  const auto body_crc = static_cast<std::uint16_t>(frame[total - 2] | (frame[total - 1] << 8U));
  const std::uint16_t body_computed = ndi_crc16(body);
  if (body_crc != body_computed) {
    return fail(ErrorCode::Parse, fmt::format("BX body CRC 0x{:04x} != computed 0x{:04x}", body_crc, body_computed));
  }
  if (const Result<void> r = decode_body(body, reply_option, out); !r) {
    out.handles.clear();
    out.passive_strays.clear();
    return r;
  }
  return {};
}

Result<NdiTrackingReply> decode_bx_reply(std::span<const std::uint8_t> frame, std::uint16_t reply_option) {
  NdiTrackingReply out;
  if (const Result<void> r = decode_bx_reply(frame, reply_option, out); !r) return std::unexpected(r.error());
  return out;
}

Result<std::vector<std::uint8_t>> encode_bx_reply(const NdiTrackingReply& reply, std::uint16_t reply_option) {
  if (const Result<void> r = detail::check_option(reply_option, "BX"); !r) return std::unexpected(r.error());
  if (reply.handles.size() > 255) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("BX reply: {} handles do not fit the u8 count", reply.handles.size()));
  }
  std::vector<std::uint8_t> out(kHeaderBytes, 0);
  put_u(out, static_cast<std::uint32_t>(reply.handles.size()), 1);
  for (const NdiHandleReport& h : reply.handles) {
    if (const Result<void> r = put_handle(out, h, reply_option); !r) return std::unexpected(r.error());
  }
  if ((reply_option & opt::kPassiveStrays) != 0) {
    if (const Result<void> r = put_markers(out, reply.passive_strays, "BX passive strays"); !r) {
      return std::unexpected(r.error());
    }
  }
  put_u(out, reply.system_status, 2);
  const std::size_t length = out.size() - kHeaderBytes;
  if (length > 0xFFFF) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("BX reply: a {}-byte body does not fit the u16 length", length));
  }
  out[0] = ndi_binary_start::kBx;
  out[1] = ndi_binary_start::kSecond;
  out[2] = static_cast<std::uint8_t>(length & 0xFFU);
  out[3] = static_cast<std::uint8_t>(length >> 8U);
  const std::uint16_t header_crc = ndi_crc16(std::span<const std::uint8_t>(out).first(4));
  out[4] = static_cast<std::uint8_t>(header_crc & 0xFFU);
  out[5] = static_cast<std::uint8_t>(header_crc >> 8U);
  const std::uint16_t body_crc = ndi_crc16(std::span<const std::uint8_t>(out).subspan(kHeaderBytes, length));
  put_u(out, body_crc, 2);
  return out;
}

}  // namespace hybridtrack::devices
