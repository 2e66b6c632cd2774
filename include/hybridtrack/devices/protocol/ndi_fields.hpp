#pragma once
/// Fixed-width fields of the NDI Combined API text replies and commands, read and written
/// (shared by the devices codecs and drivers and by the NDI emulator).

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <iterator>
#include <optional>
#include <string>
#include <string_view>

namespace hybridtrack::devices::detail {

/// The value of a hex digit (either case), or -1.
[[nodiscard]] constexpr int hex_digit(char c) noexcept {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  return -1;
}

/// A field of 1..8 hex digits, or nullopt if any character is not one.
[[nodiscard]] inline std::optional<std::uint32_t> parse_hex(std::string_view field) noexcept {
  if (field.empty() || field.size() > 8) return std::nullopt;
  std::uint32_t value = 0;
  for (const char c : field) {
    const int d = hex_digit(c);
    if (d < 0) return std::nullopt;
    value = (value << 4U) | static_cast<std::uint32_t>(d);
  }
  return value;
}

/// A field `sign + digits` ("+07238", "-013657") times `scale`, or nullopt. "-00000" gives -0.0.
[[nodiscard]] inline std::optional<double> parse_signed_decimal(std::string_view field, std::size_t digits,
                                                                double scale) noexcept {
  if (field.size() != digits + 1 || (field[0] != '+' && field[0] != '-')) return std::nullopt;
  std::int64_t magnitude = 0;
  for (const char c : field.substr(1)) {
    if (c < '0' || c > '9') return std::nullopt;
    magnitude = magnitude * 10 + (c - '0');
  }
  const double sign = field[0] == '-' ? -1.0 : 1.0;
  return sign * (static_cast<double>(magnitude) * scale);
}

/// Appends `value / scale` rounded as `sign + digits`; false (nothing appended) when it is not
/// finite or does not fit. A negative zero keeps its '-' so that a decoded "-00000" round-trips.
[[nodiscard]] inline bool append_signed_decimal(std::string& out, double value, std::size_t digits, double scale) {
  if (!std::isfinite(value)) return false;
  const double scaled = std::round(std::abs(value) / scale);
  const double limit = std::pow(10.0, static_cast<double>(digits));
  if (scaled >= limit) return false;
  out.push_back(std::signbit(value) ? '-' : '+');
  fmt::format_to(std::back_inserter(out), "{:0{}d}", static_cast<std::int64_t>(scaled), digits);
  return true;
}

/// Appends `value` as `digits` upper-case hex digits (the low bits).
inline void append_hex(std::string& out, std::uint32_t value, std::size_t digits) {
  for (std::size_t k = digits; k-- > 0;) {
    out.push_back("0123456789ABCDEF"[(value >> (4U * k)) & 0xFU]);
  }
}

/// Text for an error message: printable ASCII as is, other bytes as \xHH, a line feed as \n;
/// cut to `max_chars` input characters with "..." after.
[[nodiscard]] inline std::string printable(std::string_view text, std::size_t max_chars = 48) {
  std::string out;
  const std::size_t n = std::min(text.size(), max_chars);
  for (std::size_t k = 0; k < n; ++k) {
    const auto u = static_cast<unsigned char>(text[k]);
    if (u == '\n') {
      out += "\\n";
    } else if (u == '\r') {
      out += "\\r";
    } else if (u >= 0x20 && u <= 0x7E) {
      out.push_back(static_cast<char>(u));
    } else {
      out += fmt::format("\\x{:02X}", u);
    }
  }
  if (text.size() > n) out += "...";
  return out;
}

/// Text a byte span in error messages.
[[nodiscard]] inline std::string_view as_text(const std::uint8_t* data, std::size_t size) noexcept {
  return {reinterpret_cast<const char*>(data), size};
}

}  // namespace hybridtrack::devices::detail
