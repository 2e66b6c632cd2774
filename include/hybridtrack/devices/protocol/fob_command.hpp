#pragma once
/// Flock of Birds host commands as bytes (../shared/PROTOCOLS.md section 1): the encoders a
/// driver sends, and `decode_fob_command`, the inverse, for emulators and capture readers.
/// Every command is one byte, some with data; command data words go LSB first.

#include <array>
#include <cstddef>
#include <cstdint>
#include <initializer_list>
#include <optional>
#include <span>
#include <string_view>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/devices/protocol/fob_protocol.hpp"

namespace hybridtrack::devices {

/// The command bytes (the record-format commands are `fob_format_command`).
namespace fob_byte {
inline constexpr std::uint8_t kPoint = 'B';         ///< POINT: one record (one per bird in group mode)
inline constexpr std::uint8_t kStream = '@';        ///< STREAM: records until any other command
inline constexpr std::uint8_t kRun = 'F';           ///< RUN: wake from SLEEP
inline constexpr std::uint8_t kSleep = 'G';         ///< SLEEP: transmitter off
inline constexpr std::uint8_t kHemisphere = 'L';    ///< HEMISPHERE + axis byte + sign byte
inline constexpr std::uint8_t kButtonMode = 'M';    ///< BUTTON MODE + 0/1 (button byte in every record)
inline constexpr std::uint8_t kButtonRead = 'N';    ///< BUTTON READ: one reply byte
inline constexpr std::uint8_t kExamineValue = 'O';  ///< EXAMINE VALUE + parameter
inline constexpr std::uint8_t kChangeValue = 'P';   ///< CHANGE VALUE + parameter + data
inline constexpr std::uint8_t kReportRate1 = 'Q';   ///< report every measurement cycle
inline constexpr std::uint8_t kReportRate2 = 'R';   ///< every 2nd cycle
inline constexpr std::uint8_t kReportRate8 = 'S';   ///< every 8th cycle
inline constexpr std::uint8_t kReportRate32 = 'T';  ///< every 32nd cycle
inline constexpr std::uint8_t kFbbReset = '/';      ///< FBB RESET: reset the slave birds
inline constexpr std::uint8_t kRs232ToFbb = 0xF0;   ///< RS232-TO-FBB: 0xF0 + address prefixes the next command
}  // namespace fob_byte

/// The operating hemisphere (HEMISPHERE command, EXAMINE/CHANGE parameter 22).
enum class FobHemisphere : std::uint8_t { Forward, Aft, Upper, Lower, Left, Right };

/// The hemisphere's two bytes (axis, sign): forward 00 00, aft 00 01, upper 0C 01,
/// lower 0C 00, left 06 01, right 06 00. As a word LSB first: axis | sign << 8.
[[nodiscard]] constexpr std::array<std::uint8_t, 2> fob_hemisphere_bytes(FobHemisphere hemisphere) noexcept {
  switch (hemisphere) {
    case FobHemisphere::Forward:
      return {0x00, 0x00};
    case FobHemisphere::Aft:
      return {0x00, 0x01};
    case FobHemisphere::Upper:
      return {0x0C, 0x01};
    case FobHemisphere::Lower:
      return {0x0C, 0x00};
    case FobHemisphere::Left:
      return {0x06, 0x01};
    case FobHemisphere::Right:
      return {0x06, 0x00};
  }
  return {0x00, 0x00};
}

/// The hemisphere of the bytes (axis, sign), or `nullopt` for bytes outside the table.
[[nodiscard]] std::optional<FobHemisphere> fob_hemisphere_from_bytes(std::uint8_t axis, std::uint8_t sign) noexcept;

/// "FORWARD", "AFT", "UPPER", "LOWER", "LEFT", "RIGHT".
[[nodiscard]] std::string_view to_string(FobHemisphere hemisphere) noexcept;

/// Report rate: a record every 1, 2, 8 or 32 measurement cycles (commands Q R S T).
enum class FobReportRate : std::uint8_t { Every1, Every2, Every8, Every32 };

/// EXAMINE VALUE / CHANGE VALUE parameters (the byte after `O` or `P`).
enum class FobParameter : std::uint8_t {
  Status = 0,            ///< status word (examine only)
  Revision = 1,          ///< software revision: integer part, fraction (examine only)
  CrystalSpeed = 2,      ///< crystal speed (MHz)
  PositionScaling = 3,   ///< 0: 36 in full scale, 1: 72 in
  Filter = 4,            ///< filter on/off bits
  RateCount = 6,         ///< measurement rate count
  ErrorCode = 10,        ///< last error code (examine only)
  ModelId = 15,          ///< model text, 10 characters, blank padded (examine only)
  ExpandedError = 16,    ///< error code and its detail byte (examine only)
  FbbAddressMode = 19,   ///< 0 normal, 1 expanded, 3 super-expanded (examine only)
  Hemisphere = 22,       ///< the HEMISPHERE bytes (axis, sign)
  SerialNumber = 25,     ///< bird serial number (examine only)
  GroupMode = 35,        ///< 1: POINT and STREAM send every bird's record, each with its address
  FbbSystemStatus = 36,  ///< one status byte per FBB address (examine only)
  AutoConfig = 50,       ///< change only: configure the flock for N birds
};

/// The parameter a byte names, or `nullopt` for one this codec does not know.
[[nodiscard]] std::optional<FobParameter> fob_parameter_from_byte(std::uint8_t byte) noexcept;

/// The manual's name ("STATUS", "POSITION SCALING", "FBB SYSTEM STATUS", ...).
[[nodiscard]] std::string_view to_string(FobParameter parameter) noexcept;

/// Data bytes that CHANGE VALUE takes for `parameter` (1 or 2), or `nullopt` for a
/// parameter that can only be examined.
[[nodiscard]] std::optional<std::size_t> fob_change_data_bytes(FobParameter parameter) noexcept;

/// The bytes of one command (at most `kCapacity`, held inline: no heap).
class FobCommand {
 public:
  static constexpr std::size_t kCapacity = 4;

  FobCommand() = default;
  /// A command of the given bytes (at most `kCapacity`; more is a programming error).
  FobCommand(std::initializer_list<std::uint8_t> bytes);

  /// The bytes to send.
  [[nodiscard]] std::span<const std::uint8_t> bytes() const noexcept { return {bytes_.data(), size_}; }
  /// Number of bytes.
  [[nodiscard]] std::size_t size() const noexcept { return size_; }

  friend bool operator==(const FobCommand& a, const FobCommand& b) noexcept;

 private:
  std::array<std::uint8_t, kCapacity> bytes_{};
  std::size_t size_ = 0;
};

/// POINT `B`.
[[nodiscard]] FobCommand fob_point();
/// STREAM `@`.
[[nodiscard]] FobCommand fob_stream();
/// The record-format command of `format` (`V W X Y Z \ ]`).
[[nodiscard]] FobCommand fob_select_format(FobRecordFormat format);
/// Report rate `Q`, `R`, `S` or `T`.
[[nodiscard]] FobCommand fob_report_rate(FobReportRate rate);
/// RUN `F`.
[[nodiscard]] FobCommand fob_run();
/// SLEEP `G`.
[[nodiscard]] FobCommand fob_sleep();
/// HEMISPHERE `L` + axis + sign.
[[nodiscard]] FobCommand fob_hemisphere(FobHemisphere hemisphere);
/// BUTTON MODE `M` + 0/1: with 1, every record carries a button byte after its words.
[[nodiscard]] FobCommand fob_button_mode(bool on);
/// EXAMINE VALUE `O` + parameter (the reply: `fob_examine.hpp`).
[[nodiscard]] FobCommand fob_examine_value(FobParameter parameter);
/// CHANGE VALUE `P` + parameter + the low `fob_change_data_bytes(parameter)` bytes of
/// `value`, LSB first. `InvalidArgument` for an examine-only parameter or a value that does
/// not fit the parameter's data bytes.
[[nodiscard]] Result<FobCommand> fob_change_value(FobParameter parameter, std::uint16_t value);
/// CHANGE VALUE POSITION SCALING (3).
[[nodiscard]] FobCommand fob_change_position_scaling(FobPositionScale scale);
/// CHANGE VALUE HEMISPHERE (22): the same two bytes as the HEMISPHERE command.
[[nodiscard]] FobCommand fob_change_hemisphere(FobHemisphere hemisphere);
/// CHANGE VALUE GROUP MODE (35) 0/1.
[[nodiscard]] FobCommand fob_change_group_mode(bool on);
/// CHANGE VALUE AUTOCONFIG (50) with the number of birds, 1 to 14 (`InvalidArgument`
/// otherwise, naming the count).
[[nodiscard]] Result<FobCommand> fob_autoconfig(unsigned birds);
/// FBB RESET `/`.
[[nodiscard]] FobCommand fob_fbb_reset();
/// RS232-TO-FBB prefix `0xF0 + address`: sends the next command to the bird at `address`,
/// 1 to 15 (normal addressing). `InvalidArgument` naming the address otherwise.
[[nodiscard]] Result<FobCommand> fob_rs232_to_fbb(unsigned address);

/// What a decoded host command is.
enum class FobCommandKind : std::uint8_t {
  Point,
  Stream,
  SelectFormat,
  ReportRate,
  Run,
  Sleep,
  Hemisphere,
  ButtonMode,
  ButtonRead,
  ExamineValue,
  ChangeValue,
  FbbReset,
  Rs232ToFbb,
};

/// One host command read back from bytes. Only the fields of its `kind` are meaningful.
struct FobDecodedCommand {
  FobCommandKind kind = FobCommandKind::Point;
  std::size_t size = 0;                                      ///< bytes the command took
  FobRecordFormat format = FobRecordFormat::PositionAngles;  ///< SelectFormat
  FobReportRate rate = FobReportRate::Every1;                ///< ReportRate
  FobHemisphere hemisphere = FobHemisphere::Forward;         ///< Hemisphere
  bool button_mode = false;                                  ///< ButtonMode
  std::uint8_t parameter = 0;                                ///< ExamineValue, ChangeValue: the parameter byte as sent
  std::uint16_t value = 0;                                   ///< ChangeValue: the data, LSB first (1 or 2 bytes)
  std::uint8_t address = 0;                                  ///< Rs232ToFbb: the FBB address (1 to 15)
};

/// Reads the command at the start of `bytes` (it may be followed by others: see `size`).
/// `Parse` errors name the byte: an empty input, an unknown command byte, missing data
/// bytes, hemisphere bytes outside the table, a BUTTON MODE byte other than 0/1, a CHANGE
/// VALUE of a parameter that can only be examined or whose data length is unknown, an
/// RS232-TO-FBB address of 0.
[[nodiscard]] Result<FobDecodedCommand> decode_fob_command(std::span<const std::uint8_t> bytes);

}  // namespace hybridtrack::devices
