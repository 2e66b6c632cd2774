#include "hybridtrack/devices/protocol/fob_protocol.hpp"

namespace hybridtrack::devices {

std::optional<FobRecordFormat> fob_format_from_command(std::uint8_t command) noexcept {
  for (const FobRecordFormat format : kFobRecordFormats) {
    if (fob_format_command(format) == command) return format;
  }
  return std::nullopt;
}

std::string_view to_string(FobRecordFormat format) noexcept {
  switch (format) {
    case FobRecordFormat::Position:
      return "POSITION";
    case FobRecordFormat::Angles:
      return "ANGLES";
    case FobRecordFormat::Matrix:
      return "MATRIX";
    case FobRecordFormat::PositionAngles:
      return "POSITION/ANGLES";
    case FobRecordFormat::PositionMatrix:
      return "POSITION/MATRIX";
    case FobRecordFormat::Quaternion:
      return "QUATERNION";
    case FobRecordFormat::PositionQuaternion:
      return "POSITION/QUATERNION";
  }
  return "?";
}

}  // namespace hybridtrack::devices
