#include <array>

#include "hybridtrack/devices/protocol/ndi_protocol.hpp"

namespace hybridtrack::devices {
namespace {

/// The byte-wise table of the reflected polynomial 0xA001 (CRC-16/ARC).
constexpr std::array<std::uint16_t, 256> make_crc_table() {
  std::array<std::uint16_t, 256> table{};
  for (std::size_t byte = 0; byte < table.size(); ++byte) {
    auto crc = static_cast<std::uint16_t>(byte);
    for (int bit = 0; bit < 8; ++bit) {
      crc = (crc & 1U) != 0 ? static_cast<std::uint16_t>((crc >> 1U) ^ 0xA001U) : static_cast<std::uint16_t>(crc >> 1U);
    }
    table[byte] = crc;
  }
  return table;
}

constexpr std::array<std::uint16_t, 256> kCrcTable = make_crc_table();

}  // namespace

std::uint16_t ndi_crc16(std::span<const std::uint8_t> bytes) noexcept {
  std::uint16_t crc = 0;
  for (const std::uint8_t b : bytes) {
    crc = static_cast<std::uint16_t>((crc >> 8U) ^ kCrcTable[(crc ^ b) & 0xFFU]);
  }
  return crc;
}

std::uint16_t ndi_crc16(std::string_view text) noexcept {
  std::uint16_t crc = 0;
  for (const char c : text) {
    crc = static_cast<std::uint16_t>((crc >> 8U) ^ kCrcTable[(crc ^ static_cast<unsigned char>(c)) & 0xFFU]);
  }
  return crc;
}

}  // namespace hybridtrack::devices
