#include "hybridtrack/emulators/emulator.hpp"

#include <fmt/format.h>

#include <array>
#include <charconv>
#include <utility>

namespace hybridtrack::devices {

namespace {

constexpr std::array<std::pair<EmulatorFaultKind, std::string_view>, 5> kNames{{
    {EmulatorFaultKind::DropBytes, "drop-bytes"},
    {EmulatorFaultKind::BadCrc, "bad-crc"},
    {EmulatorFaultKind::Stall, "stall"},
    {EmulatorFaultKind::Unplug, "unplug"},
    {EmulatorFaultKind::Garbage, "garbage"},
}};

}  // namespace

std::string_view to_string(EmulatorFaultKind kind) noexcept {
  for (const auto& [k, name] : kNames) {
    if (k == kind) return name;
  }
  return "unknown";
}

void append_line_noise(std::string& out, std::size_t count, std::uint64_t& state) {
  if (state == 0) state = 0x9E3779B97F4A7C15ull;
  for (std::size_t i = 0; i < count; ++i) {
    state ^= state << 13;
    state ^= state >> 7;
    state ^= state << 17;
    out.push_back(static_cast<char>(state >> 56));
  }
}

Result<EmulatorFault> parse_emulator_fault(std::string_view text) {
  const std::size_t colon = text.find(':');
  const std::string_view name = text.substr(0, colon);
  EmulatorFault fault;
  bool known = false;
  for (const auto& [k, n] : kNames) {
    if (n == name) {
      fault.kind = k;
      known = true;
    }
  }
  if (!known) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("fault '{}': unknown kind '{}' (drop-bytes, bad-crc, stall, unplug, garbage)", text, name));
  }
  if (colon == std::string_view::npos) return fault;
  const std::string_view number = text.substr(colon + 1);
  std::uint64_t n = 0;
  const auto [end, ec] = std::from_chars(number.data(), number.data() + number.size(), n);
  if (number.empty() || ec != std::errc{} || end != number.data() + number.size() || n == 0 || n > 3'600'000) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("fault '{}': '{}' is not a count or duration in 1..3600000", text, number));
  }
  if (fault.kind == EmulatorFaultKind::Stall || fault.kind == EmulatorFaultKind::Unplug) {
    fault.duration = std::chrono::milliseconds(static_cast<std::int64_t>(n));
  } else {
    fault.count = static_cast<std::size_t>(n);
  }
  return fault;
}

}  // namespace hybridtrack::devices
