#include "hybridtrack/devices/protocol/fob_command.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cassert>

namespace hybridtrack::devices {
namespace {

constexpr std::array<FobHemisphere, 6> kHemispheres{FobHemisphere::Forward, FobHemisphere::Aft,  FobHemisphere::Upper,
                                                    FobHemisphere::Lower,   FobHemisphere::Left, FobHemisphere::Right};

constexpr std::array<FobParameter, 15> kParameters{
    FobParameter::Status,          FobParameter::Revision,        FobParameter::CrystalSpeed,
    FobParameter::PositionScaling, FobParameter::Filter,          FobParameter::RateCount,
    FobParameter::ErrorCode,       FobParameter::ModelId,         FobParameter::ExpandedError,
    FobParameter::FbbAddressMode,  FobParameter::Hemisphere,      FobParameter::SerialNumber,
    FobParameter::GroupMode,       FobParameter::FbbSystemStatus, FobParameter::AutoConfig};

constexpr std::uint8_t byte_of(FobParameter parameter) {
  return static_cast<std::uint8_t>(parameter);
}

/// The parameter's name and number for messages: "MODEL ID (15)".
std::string describe(std::uint8_t parameter) {
  if (const auto known = fob_parameter_from_byte(parameter)) {
    return fmt::format("{} ({})", to_string(*known), parameter);
  }
  return fmt::format("parameter {}", parameter);
}

}  // namespace

std::optional<FobHemisphere> fob_hemisphere_from_bytes(std::uint8_t axis, std::uint8_t sign) noexcept {
  for (const FobHemisphere h : kHemispheres) {
    const auto bytes = fob_hemisphere_bytes(h);
    if (bytes[0] == axis && bytes[1] == sign) return h;
  }
  return std::nullopt;
}

std::string_view to_string(FobHemisphere hemisphere) noexcept {
  switch (hemisphere) {
    case FobHemisphere::Forward:
      return "FORWARD";
    case FobHemisphere::Aft:
      return "AFT";
    case FobHemisphere::Upper:
      return "UPPER";
    case FobHemisphere::Lower:
      return "LOWER";
    case FobHemisphere::Left:
      return "LEFT";
    case FobHemisphere::Right:
      return "RIGHT";
  }
  return "?";
}

std::optional<FobParameter> fob_parameter_from_byte(std::uint8_t byte) noexcept {
  for (const FobParameter p : kParameters) {
    if (byte_of(p) == byte) return p;
  }
  return std::nullopt;
}

std::string_view to_string(FobParameter parameter) noexcept {
  switch (parameter) {
    case FobParameter::Status:
      return "STATUS";
    case FobParameter::Revision:
      return "REVISION";
    case FobParameter::CrystalSpeed:
      return "CRYSTAL SPEED";
    case FobParameter::PositionScaling:
      return "POSITION SCALING";
    case FobParameter::Filter:
      return "FILTER";
    case FobParameter::RateCount:
      return "RATE COUNT";
    case FobParameter::ErrorCode:
      return "ERROR CODE";
    case FobParameter::ModelId:
      return "MODEL ID";
    case FobParameter::ExpandedError:
      return "EXPANDED ERROR";
    case FobParameter::FbbAddressMode:
      return "FBB ADDR MODE";
    case FobParameter::Hemisphere:
      return "HEMISPHERE";
    case FobParameter::SerialNumber:
      return "SERIAL #";
    case FobParameter::GroupMode:
      return "GROUP MODE";
    case FobParameter::FbbSystemStatus:
      return "FBB SYSTEM STATUS";
    case FobParameter::AutoConfig:
      return "AUTOCONFIG";
  }
  return "?";
}

std::optional<std::size_t> fob_change_data_bytes(FobParameter parameter) noexcept {
  switch (parameter) {
    case FobParameter::CrystalSpeed:
    case FobParameter::PositionScaling:
    case FobParameter::Filter:
    case FobParameter::RateCount:
    case FobParameter::Hemisphere:
      return 2;
    case FobParameter::GroupMode:
    case FobParameter::AutoConfig:
      return 1;
    case FobParameter::Status:
    case FobParameter::Revision:
    case FobParameter::ErrorCode:
    case FobParameter::ModelId:
    case FobParameter::ExpandedError:
    case FobParameter::FbbAddressMode:
    case FobParameter::SerialNumber:
    case FobParameter::FbbSystemStatus:
      return std::nullopt;
  }
  return std::nullopt;
}

FobCommand::FobCommand(std::initializer_list<std::uint8_t> bytes) {
  assert(bytes.size() <= kCapacity);
  size_ = std::min(bytes.size(), kCapacity);
  std::copy_n(bytes.begin(), size_, bytes_.begin());
}

bool operator==(const FobCommand& a, const FobCommand& b) noexcept {
  return std::ranges::equal(a.bytes(), b.bytes());
}

FobCommand fob_point() {
  return {fob_byte::kPoint};
}
FobCommand fob_stream() {
  return {fob_byte::kStream};
}
FobCommand fob_select_format(FobRecordFormat format) {
  return {fob_format_command(format)};
}

FobCommand fob_report_rate(FobReportRate rate) {
  switch (rate) {
    case FobReportRate::Every1:
      return {fob_byte::kReportRate1};
    case FobReportRate::Every2:
      return {fob_byte::kReportRate2};
    case FobReportRate::Every8:
      return {fob_byte::kReportRate8};
    case FobReportRate::Every32:
      return {fob_byte::kReportRate32};
  }
  return {fob_byte::kReportRate1};
}

FobCommand fob_run() {
  return {fob_byte::kRun};
}
FobCommand fob_sleep() {
  return {fob_byte::kSleep};
}

FobCommand fob_hemisphere(FobHemisphere hemisphere) {
  const auto b = fob_hemisphere_bytes(hemisphere);
  return {fob_byte::kHemisphere, b[0], b[1]};
}

FobCommand fob_button_mode(bool on) {
  return {fob_byte::kButtonMode, static_cast<std::uint8_t>(on ? 1 : 0)};
}

FobCommand fob_examine_value(FobParameter parameter) {
  return {fob_byte::kExamineValue, byte_of(parameter)};
}

Result<FobCommand> fob_change_value(FobParameter parameter, std::uint16_t value) {
  const auto data_bytes = fob_change_data_bytes(parameter);
  if (!data_bytes) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("FOB {} can only be examined, not changed", describe(byte_of(parameter))));
  }
  const auto lsb = static_cast<std::uint8_t>(value & 0xFFu);
  const auto msb = static_cast<std::uint8_t>(value >> 8);
  if (*data_bytes == 1) {
    if (value > 0xFF) {
      return fail(ErrorCode::InvalidArgument,
                  fmt::format("FOB CHANGE VALUE {}: value {} does not fit its one data byte",
                              describe(byte_of(parameter)), value));
    }
    return FobCommand{fob_byte::kChangeValue, byte_of(parameter), lsb};
  }
  return FobCommand{fob_byte::kChangeValue, byte_of(parameter), lsb, msb};
}

FobCommand fob_change_position_scaling(FobPositionScale scale) {
  return {fob_byte::kChangeValue, byte_of(FobParameter::PositionScaling), static_cast<std::uint8_t>(scale), 0x00};
}

FobCommand fob_change_hemisphere(FobHemisphere hemisphere) {
  const auto b = fob_hemisphere_bytes(hemisphere);
  return {fob_byte::kChangeValue, byte_of(FobParameter::Hemisphere), b[0], b[1]};
}

FobCommand fob_change_group_mode(bool on) {
  return {fob_byte::kChangeValue, byte_of(FobParameter::GroupMode), static_cast<std::uint8_t>(on ? 1 : 0)};
}

Result<FobCommand> fob_autoconfig(unsigned birds) {
  if (birds < 1 || birds > 14) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("FOB AUTOCONFIG for {} birds: a flock has 1 to 14 birds in normal addressing", birds));
  }
  return FobCommand{fob_byte::kChangeValue, byte_of(FobParameter::AutoConfig), static_cast<std::uint8_t>(birds)};
}

FobCommand fob_fbb_reset() {
  return {fob_byte::kFbbReset};
}

Result<FobCommand> fob_rs232_to_fbb(unsigned address) {
  if (address < 1 || address > 15) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("FOB RS232-TO-FBB address {} is outside 1..15 (the prefix is 0xF0 + address)", address));
  }
  return FobCommand{static_cast<std::uint8_t>(fob_byte::kRs232ToFbb + address)};
}

Result<FobDecodedCommand> decode_fob_command(std::span<const std::uint8_t> bytes) {
  if (bytes.empty()) return fail(ErrorCode::Parse, "FOB command: no bytes");
  const std::uint8_t first = bytes[0];
  FobDecodedCommand out;
  out.size = 1;
  const auto need = [&](std::size_t total, std::string_view name) -> Result<void> {
    if (bytes.size() < total) {
      return fail(ErrorCode::Parse, fmt::format("FOB {} command (0x{:02X}) needs {} data byte(s), {} given", name,
                                                first, total - 1, bytes.size() - 1));
    }
    out.size = total;
    return {};
  };

  if (const auto format = fob_format_from_command(first)) {
    out.kind = FobCommandKind::SelectFormat;
    out.format = *format;
    return out;
  }
  if (first > fob_byte::kRs232ToFbb) {  // 0xF1..0xFF
    out.kind = FobCommandKind::Rs232ToFbb;
    out.address = static_cast<std::uint8_t>(first - fob_byte::kRs232ToFbb);
    return out;
  }
  switch (first) {
    case fob_byte::kPoint:
      out.kind = FobCommandKind::Point;
      return out;
    case fob_byte::kStream:
      out.kind = FobCommandKind::Stream;
      return out;
    case fob_byte::kRun:
      out.kind = FobCommandKind::Run;
      return out;
    case fob_byte::kSleep:
      out.kind = FobCommandKind::Sleep;
      return out;
    case fob_byte::kButtonRead:
      out.kind = FobCommandKind::ButtonRead;
      return out;
    case fob_byte::kFbbReset:
      out.kind = FobCommandKind::FbbReset;
      return out;
    case fob_byte::kReportRate1:
    case fob_byte::kReportRate2:
    case fob_byte::kReportRate8:
    case fob_byte::kReportRate32:
      out.kind = FobCommandKind::ReportRate;
      out.rate = first == fob_byte::kReportRate1   ? FobReportRate::Every1
                 : first == fob_byte::kReportRate2 ? FobReportRate::Every2
                 : first == fob_byte::kReportRate8 ? FobReportRate::Every8
                                                   : FobReportRate::Every32;
      return out;
    case fob_byte::kHemisphere: {
      if (auto ok = need(3, "HEMISPHERE"); !ok) return std::unexpected(ok.error());
      const auto h = fob_hemisphere_from_bytes(bytes[1], bytes[2]);
      if (!h) {
        return fail(ErrorCode::Parse, fmt::format("FOB HEMISPHERE bytes {:02X} {:02X} are none of the six hemispheres",
                                                  bytes[1], bytes[2]));
      }
      out.kind = FobCommandKind::Hemisphere;
      out.hemisphere = *h;
      return out;
    }
    case fob_byte::kButtonMode: {
      if (auto ok = need(2, "BUTTON MODE"); !ok) return std::unexpected(ok.error());
      if (bytes[1] > 1) {
        return fail(ErrorCode::Parse, fmt::format("FOB BUTTON MODE byte 0x{:02X} is neither 0 nor 1", bytes[1]));
      }
      out.kind = FobCommandKind::ButtonMode;
      out.button_mode = bytes[1] == 1;
      return out;
    }
    case fob_byte::kExamineValue: {
      if (auto ok = need(2, "EXAMINE VALUE"); !ok) return std::unexpected(ok.error());
      out.kind = FobCommandKind::ExamineValue;
      out.parameter = bytes[1];
      return out;
    }
    case fob_byte::kChangeValue: {
      if (auto ok = need(2, "CHANGE VALUE"); !ok) return std::unexpected(ok.error());
      const auto parameter = fob_parameter_from_byte(bytes[1]);
      const auto data_bytes = parameter ? fob_change_data_bytes(*parameter) : std::nullopt;
      if (!data_bytes) {
        return fail(ErrorCode::Parse, fmt::format("FOB CHANGE VALUE of {}: {}", describe(bytes[1]),
                                                  parameter ? "that parameter can only be examined"
                                                            : "its data length is unknown to this codec"));
      }
      if (auto ok = need(2 + *data_bytes, "CHANGE VALUE"); !ok) return std::unexpected(ok.error());
      out.kind = FobCommandKind::ChangeValue;
      out.parameter = bytes[1];
      out.value = *data_bytes == 1 ? bytes[2] : static_cast<std::uint16_t>(bytes[2] | (bytes[3] << 8));
      return out;
    }
    case fob_byte::kRs232ToFbb:
      return fail(ErrorCode::Parse, "FOB RS232-TO-FBB prefix 0xF0 names address 0; addresses start at 1");
    default:
      break;
  }
  return fail(ErrorCode::Parse, fmt::format("FOB command byte 0x{:02X} is not a command this codec knows", first));
}

}  // namespace hybridtrack::devices
