#include "hybridtrack/devices/emulator.hpp"

#include <fmt/format.h>

#include <array>
#include <charconv>
#include <utility>

namespace hybridtrack::devices {

namespace {

constexpr std::array<std::pair<EmulatorFaultKind, std::string_view>, 4> kNames{{
    {EmulatorFaultKind::DropBytes, "drop-bytes"},
    {EmulatorFaultKind::BadCrc, "bad-crc"},
    {EmulatorFaultKind::Stall, "stall"},
    {EmulatorFaultKind::Unplug, "unplug"},
}};

}  // namespace

std::string_view to_string(EmulatorFaultKind kind) noexcept {
  for (const auto& [k, name] : kNames) {
    if (k == kind) return name;
  }
  return "unknown";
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
                fmt::format("fault '{}': unknown kind '{}' (drop-bytes, bad-crc, stall, unplug)", text, name));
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
