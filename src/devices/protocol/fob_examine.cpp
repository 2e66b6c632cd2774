#include "hybridtrack/devices/protocol/fob_examine.hpp"

#include <fmt/format.h>

#include <algorithm>

namespace hybridtrack::devices {
namespace {

/// Checks the reply length of `parameter`.
Result<void> check_length(FobParameter parameter, std::span<const std::uint8_t> reply,
                          FobAddressMode mode = FobAddressMode::Normal) {
  const auto expected = fob_examine_reply_bytes(parameter, mode);
  if (!expected) return std::unexpected(expected.error());
  if (reply.size() != *expected) {
    return fail(ErrorCode::Parse,
                fmt::format("FOB EXAMINE {} ({}) reply is {} byte(s), expected {}", to_string(parameter),
                            static_cast<unsigned>(parameter), reply.size(), *expected));
  }
  return {};
}

std::uint16_t word_lsb_first(std::span<const std::uint8_t> reply) {
  return static_cast<std::uint16_t>(reply[0] | (reply[1] << 8));
}

std::optional<FobRecordFormat> format_of_status_code(unsigned code) {
  switch (code) {
    case 1:
      return FobRecordFormat::Position;
    case 2:
      return FobRecordFormat::Angles;
    case 3:
      return FobRecordFormat::Matrix;
    case 4:
      return FobRecordFormat::PositionAngles;
    case 5:
      return FobRecordFormat::PositionMatrix;
    case 7:
      return FobRecordFormat::Quaternion;
    case 8:
      return FobRecordFormat::PositionQuaternion;
    default:
      return std::nullopt;
  }
}

template <class T>
Result<FobExamineValue> widen(Result<T> value) {
  if (!value) return std::unexpected(value.error());
  return FobExamineValue(std::move(*value));
}

}  // namespace

Result<std::size_t> fob_examine_reply_bytes(FobParameter parameter, FobAddressMode mode) {
  switch (parameter) {
    case FobParameter::Status:
    case FobParameter::Revision:
    case FobParameter::CrystalSpeed:
    case FobParameter::PositionScaling:
    case FobParameter::Filter:
    case FobParameter::RateCount:
    case FobParameter::ExpandedError:
    case FobParameter::Hemisphere:
    case FobParameter::SerialNumber:
      return std::size_t{2};
    case FobParameter::ErrorCode:
    case FobParameter::FbbAddressMode:
    case FobParameter::GroupMode:
      return std::size_t{1};
    case FobParameter::ModelId:
      return std::size_t{10};
    case FobParameter::FbbSystemStatus:
      return std::size_t{fob_max_address(mode)};
    case FobParameter::AutoConfig:
      break;
  }
  return fail(ErrorCode::InvalidArgument, fmt::format("FOB {} ({}) can only be changed, not examined",
                                                      to_string(parameter), static_cast<unsigned>(parameter)));
}

std::size_t FobSystemStatus::accessible_count() const noexcept {
  return static_cast<std::size_t>(std::ranges::count_if(devices, [](const FobBusDevice& d) { return d.accessible(); }));
}

Result<FobStatus> decode_fob_status(std::span<const std::uint8_t> reply) {
  if (auto ok = check_length(FobParameter::Status, reply); !ok) return std::unexpected(ok.error());
  const std::uint16_t w = word_lsb_first(reply);
  const auto bit = [w](unsigned n) { return ((w >> n) & 1u) != 0; };
  FobStatus s;
  s.word = w;
  s.master = bit(15);
  s.initialized = bit(14);
  s.error = bit(13);
  s.running = bit(12);
  s.host_sync = bit(11);
  s.expanded_addressing = bit(10);
  s.crt_sync = bit(9);
  s.no_sync = bit(8);
  s.factory_test = bit(7);
  s.xoff = bit(6);
  s.sleeping = bit(5);
  s.format = format_of_status_code((w >> 1) & 0x0Fu);
  s.streaming = bit(0);
  return s;
}

Result<FobRevision> decode_fob_revision(std::span<const std::uint8_t> reply) {
  if (auto ok = check_length(FobParameter::Revision, reply); !ok) return std::unexpected(ok.error());
  if (reply[1] > 99) {
    return fail(ErrorCode::Parse, fmt::format("FOB REVISION fraction byte {} is not hundredths (0..99)",
                                              static_cast<unsigned>(reply[1])));
  }
  return FobRevision{reply[0], reply[1]};
}

Result<FobPositionScale> decode_fob_position_scaling(std::span<const std::uint8_t> reply) {
  if (auto ok = check_length(FobParameter::PositionScaling, reply); !ok) return std::unexpected(ok.error());
  const std::uint16_t w = word_lsb_first(reply);
  if (w == 0) return FobPositionScale::Inches36;
  if (w == 1) return FobPositionScale::Inches72;
  return fail(ErrorCode::Parse,
              fmt::format("FOB POSITION SCALING word 0x{:04X} is neither 0 (36 in) nor 1 (72 in)", w));
}

Result<FobWordValue> decode_fob_word_value(FobParameter parameter, std::span<const std::uint8_t> reply) {
  if (parameter != FobParameter::CrystalSpeed && parameter != FobParameter::Filter &&
      parameter != FobParameter::RateCount && parameter != FobParameter::SerialNumber) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("FOB {} is not a plain-word parameter (CRYSTAL SPEED, FILTER, RATE COUNT, SERIAL #)",
                            to_string(parameter)));
  }
  if (auto ok = check_length(parameter, reply); !ok) return std::unexpected(ok.error());
  return FobWordValue{parameter, word_lsb_first(reply)};
}

Result<FobErrorCode> decode_fob_error_code(std::span<const std::uint8_t> reply) {
  if (auto ok = check_length(FobParameter::ErrorCode, reply); !ok) return std::unexpected(ok.error());
  return FobErrorCode{reply[0]};
}

Result<FobExpandedError> decode_fob_expanded_error(std::span<const std::uint8_t> reply) {
  if (auto ok = check_length(FobParameter::ExpandedError, reply); !ok) return std::unexpected(ok.error());
  return FobExpandedError{reply[0], reply[1]};
}

Result<FobModelId> decode_fob_model_id(std::span<const std::uint8_t> reply) {
  if (auto ok = check_length(FobParameter::ModelId, reply); !ok) return std::unexpected(ok.error());
  std::size_t end = reply.size();
  while (end > 0 && (reply[end - 1] == ' ' || reply[end - 1] == 0)) --end;
  FobModelId id;
  id.text.reserve(end);
  for (std::size_t i = 0; i < end; ++i) {
    const std::uint8_t c = reply[i];
    if (c < 0x20 || c > 0x7E) {
      return fail(ErrorCode::Parse,
                  fmt::format("FOB MODEL ID byte {} (0x{:02X}) is not printable ASCII", i, static_cast<unsigned>(c)));
    }
    id.text.push_back(static_cast<char>(c));
  }
  return id;
}

Result<FobAddressMode> decode_fob_address_mode(std::span<const std::uint8_t> reply) {
  if (auto ok = check_length(FobParameter::FbbAddressMode, reply); !ok) return std::unexpected(ok.error());
  switch (reply[0]) {
    case 0:
      return FobAddressMode::Normal;
    case 1:
      return FobAddressMode::Expanded;
    case 3:
      return FobAddressMode::SuperExpanded;
    default:
      break;
  }
  return fail(ErrorCode::Parse, fmt::format("FOB FBB ADDR MODE byte {} is none of 0 (normal), 1 (expanded), "
                                            "3 (super-expanded)",
                                            static_cast<unsigned>(reply[0])));
}

Result<FobHemisphere> decode_fob_hemisphere(std::span<const std::uint8_t> reply) {
  if (auto ok = check_length(FobParameter::Hemisphere, reply); !ok) return std::unexpected(ok.error());
  if (const auto h = fob_hemisphere_from_bytes(reply[0], reply[1])) return *h;
  return fail(ErrorCode::Parse,
              fmt::format("FOB HEMISPHERE bytes {:02X} {:02X} are none of the six hemispheres", reply[0], reply[1]));
}

Result<FobGroupMode> decode_fob_group_mode(std::span<const std::uint8_t> reply) {
  if (auto ok = check_length(FobParameter::GroupMode, reply); !ok) return std::unexpected(ok.error());
  if (reply[0] > 1) {
    return fail(ErrorCode::Parse,
                fmt::format("FOB GROUP MODE byte {} is neither 0 nor 1", static_cast<unsigned>(reply[0])));
  }
  return FobGroupMode{reply[0] == 1};
}

Result<FobSystemStatus> decode_fob_system_status(std::span<const std::uint8_t> reply, FobAddressMode mode) {
  if (auto ok = check_length(FobParameter::FbbSystemStatus, reply, mode); !ok) return std::unexpected(ok.error());
  FobSystemStatus status;
  status.devices.reserve(reply.size());
  for (const std::uint8_t b : reply) status.devices.push_back(FobBusDevice{b});
  return status;
}

Result<FobExamineValue> decode_fob_examine_reply(FobParameter parameter, std::span<const std::uint8_t> reply,
                                                 FobAddressMode mode) {
  switch (parameter) {
    case FobParameter::Status:
      return widen(decode_fob_status(reply));
    case FobParameter::Revision:
      return widen(decode_fob_revision(reply));
    case FobParameter::PositionScaling:
      return widen(decode_fob_position_scaling(reply));
    case FobParameter::CrystalSpeed:
    case FobParameter::Filter:
    case FobParameter::RateCount:
    case FobParameter::SerialNumber:
      return widen(decode_fob_word_value(parameter, reply));
    case FobParameter::ErrorCode:
      return widen(decode_fob_error_code(reply));
    case FobParameter::ExpandedError:
      return widen(decode_fob_expanded_error(reply));
    case FobParameter::ModelId:
      return widen(decode_fob_model_id(reply));
    case FobParameter::FbbAddressMode:
      return widen(decode_fob_address_mode(reply));
    case FobParameter::Hemisphere:
      return widen(decode_fob_hemisphere(reply));
    case FobParameter::GroupMode:
      return widen(decode_fob_group_mode(reply));
    case FobParameter::FbbSystemStatus:
      return widen(decode_fob_system_status(reply, mode));
    case FobParameter::AutoConfig:
      break;
  }
  return fail(ErrorCode::InvalidArgument, fmt::format("FOB {} ({}) can only be changed, not examined",
                                                      to_string(parameter), static_cast<unsigned>(parameter)));
}

}  // namespace hybridtrack::devices
