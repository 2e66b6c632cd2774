#pragma once
/// Bytes for protocol tests: golden vectors written as hex, and text as bytes.
#include <cstdint>
#include <string_view>
#include <vector>

namespace hybridtrack::testing {

/// The bytes of `hex`: pairs of hex digits (either case); anything else (spaces, line
/// breaks) is skipped, so vectors can be grouped as a manual prints them.
inline std::vector<std::uint8_t> from_hex(std::string_view hex) {
  std::vector<std::uint8_t> out;
  int high = -1;
  for (const char c : hex) {
    int v = -1;
    if (c >= '0' && c <= '9') v = c - '0';
    if (c >= 'a' && c <= 'f') v = c - 'a' + 10;
    if (c >= 'A' && c <= 'F') v = c - 'A' + 10;
    if (v < 0) continue;
    if (high < 0) {
      high = v;
    } else {
      out.push_back(static_cast<std::uint8_t>(high * 16 + v));
      high = -1;
    }
  }
  return out;
}

/// The bytes of `text`.
inline std::vector<std::uint8_t> bytes_of(std::string_view text) {
  return {text.begin(), text.end()};
}

}  // namespace hybridtrack::testing
