#pragma once
/// Ascension Flock of Birds (RS-232): what the pieces of the codec share. The record
/// formats and their sizes, the position scale, and the packing of 16-bit words into two
/// 7-bit bytes with the phasing bit (../shared/PROTOCOLS.md section 1).
///
/// The rest of the codec, one idea per header:
///  - `fob_command.hpp`: host commands as bytes (and back, for emulators and log readers);
///  - `fob_examine.hpp`: EXAMINE VALUE replies;
///  - `fob_record.hpp`: data records to and from positions, angles, matrices, quaternions
///    and `Pose`;
///  - `fob_framer.hpp`: whole records from a byte stream.
///
/// Frames: the device frame is the transmitter's, the sensor frame the receiver's (the
/// Bird's own names). Positions are sent in inches and converted to mm here.

#include <array>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string_view>

namespace hybridtrack::devices {

/// Bit 7: set in the first byte of a data record and in no other byte of it.
inline constexpr std::uint8_t kFobPhasingBit = 0x80;

/// Millimetres per inch (positions are sent in inches).
inline constexpr double kMmPerInch = 25.4;

/// Resolution of one data word relative to its full scale: a word carries 14 significant
/// bits (its two low bits are always zero), so it moves in steps of 4/32768 = 2^-13.
inline constexpr double kFobWordStep = 4.0 / 32768.0;

/// The data record formats, each selected by its own one-byte command (`V W X Y Z \ ]`).
enum class FobRecordFormat : std::uint8_t {
  Position,            ///< `V`: x y z (3 words)
  Angles,              ///< `W`: azimuth, elevation, roll (3 words)
  Matrix,              ///< `X`: 9 matrix elements, column by column (9 words)
  PositionAngles,      ///< `Y`: `V` then `W` (6 words); the Bird's format after power-up
  PositionMatrix,      ///< `Z`: `V` then `X` (12 words)
  Quaternion,          ///< `\` (0x5C): q0 q1 q2 q3, scalar first (4 words)
  PositionQuaternion,  ///< `]` (0x5D): `V` then `\` (7 words)
};

/// Every format, in enum order (for tests and loops).
inline constexpr std::array<FobRecordFormat, 7> kFobRecordFormats{
    FobRecordFormat::Position,          FobRecordFormat::Angles,         FobRecordFormat::Matrix,
    FobRecordFormat::PositionAngles,    FobRecordFormat::PositionMatrix, FobRecordFormat::Quaternion,
    FobRecordFormat::PositionQuaternion};

/// Number of 16-bit words in a record of `format` (3, 3, 9, 6, 12, 4, 7).
[[nodiscard]] constexpr std::size_t fob_record_words(FobRecordFormat format) noexcept {
  switch (format) {
    case FobRecordFormat::Position:
    case FobRecordFormat::Angles:
      return 3;
    case FobRecordFormat::Matrix:
      return 9;
    case FobRecordFormat::PositionAngles:
      return 6;
    case FobRecordFormat::PositionMatrix:
      return 12;
    case FobRecordFormat::Quaternion:
      return 4;
    case FobRecordFormat::PositionQuaternion:
      return 7;
  }
  return 0;
}

/// Whether records of `format` carry a position (its first 3 words).
[[nodiscard]] constexpr bool fob_has_position(FobRecordFormat format) noexcept {
  return format == FobRecordFormat::Position || format == FobRecordFormat::PositionAngles ||
         format == FobRecordFormat::PositionMatrix || format == FobRecordFormat::PositionQuaternion;
}
/// Whether records of `format` carry azimuth, elevation and roll.
[[nodiscard]] constexpr bool fob_has_angles(FobRecordFormat format) noexcept {
  return format == FobRecordFormat::Angles || format == FobRecordFormat::PositionAngles;
}
/// Whether records of `format` carry the 9 matrix elements.
[[nodiscard]] constexpr bool fob_has_matrix(FobRecordFormat format) noexcept {
  return format == FobRecordFormat::Matrix || format == FobRecordFormat::PositionMatrix;
}
/// Whether records of `format` carry a quaternion.
[[nodiscard]] constexpr bool fob_has_quaternion(FobRecordFormat format) noexcept {
  return format == FobRecordFormat::Quaternion || format == FobRecordFormat::PositionQuaternion;
}
/// Whether records of `format` carry an orientation (angles, matrix or quaternion).
[[nodiscard]] constexpr bool fob_has_orientation(FobRecordFormat format) noexcept {
  return format != FobRecordFormat::Position;
}

/// The command byte that selects `format` ('V', 'W', 'X', 'Y', 'Z', 0x5C, 0x5D).
[[nodiscard]] constexpr std::uint8_t fob_format_command(FobRecordFormat format) noexcept {
  switch (format) {
    case FobRecordFormat::Position:
      return 'V';
    case FobRecordFormat::Angles:
      return 'W';
    case FobRecordFormat::Matrix:
      return 'X';
    case FobRecordFormat::PositionAngles:
      return 'Y';
    case FobRecordFormat::PositionMatrix:
      return 'Z';
    case FobRecordFormat::Quaternion:
      return 0x5C;
    case FobRecordFormat::PositionQuaternion:
      return 0x5D;
  }
  return 0;
}

/// The format a command byte selects, or `nullopt` when the byte selects none.
[[nodiscard]] std::optional<FobRecordFormat> fob_format_from_command(std::uint8_t command) noexcept;

/// The manual's name: "POSITION", "ANGLES", "MATRIX", "POSITION/ANGLES", "POSITION/MATRIX",
/// "QUATERNION", "POSITION/QUATERNION".
[[nodiscard]] std::string_view to_string(FobRecordFormat format) noexcept;

/// Bytes of one record: 2 per word, one more with button mode (the button byte follows the
/// words), one more in group mode (the FBB address of the bird comes last).
[[nodiscard]] constexpr std::size_t fob_record_bytes(FobRecordFormat format, bool group_mode,
                                                     bool button_mode = false) noexcept {
  return 2 * fob_record_words(format) + (button_mode ? 1 : 0) + (group_mode ? 1 : 0);
}

/// The largest record: POSITION/MATRIX with the button byte and the group address.
inline constexpr std::size_t kFobMaxRecordBytes = fob_record_bytes(FobRecordFormat::PositionMatrix, true, true);

/// What a bird's records look like: its format, and the bytes that follow the words.
struct FobRecordLayout {
  FobRecordFormat format = FobRecordFormat::PositionAngles;  ///< the power-up format
  bool button_mode = false;                                  ///< BUTTON MODE `M` 1: a button byte follows the words
  bool group_mode = false;  ///< GROUP MODE (parameter 35) 1: the FBB address byte comes last

  /// Bytes of one record in this layout.
  [[nodiscard]] constexpr std::size_t bytes() const noexcept {
    return fob_record_bytes(format, group_mode, button_mode);
  }
  friend constexpr bool operator==(const FobRecordLayout&, const FobRecordLayout&) = default;
};

/// Position full scale, EXAMINE/CHANGE parameter 3 (POSITION SCALING).
enum class FobPositionScale : std::uint8_t {
  Inches36 = 0,  ///< standard range transmitter: +-36 in (914.4 mm)
  Inches72 = 1,  ///< +-72 in (1828.8 mm)
};

/// Full scale of positions (inches): a position word w means w * FS / 32768 in.
[[nodiscard]] constexpr double fob_full_scale_in(FobPositionScale scale) noexcept {
  return scale == FobPositionScale::Inches72 ? 72.0 : 36.0;
}
/// Full scale of positions (mm).
[[nodiscard]] constexpr double fob_full_scale_mm(FobPositionScale scale) noexcept {
  return fob_full_scale_in(scale) * kMmPerInch;
}
/// Resolution of a position (mm): 0.1116 mm at 36 in, 0.2232 mm at 72 in.
[[nodiscard]] constexpr double fob_position_step_mm(FobPositionScale scale) noexcept {
  return fob_full_scale_mm(scale) * kFobWordStep;
}

/// The 16-bit word sent as the bytes `ls`, `ms` (LS byte first; bit 7 of each ignored):
/// `(MS << 9) | (LS7 << 2)` as a signed 16-bit value.
[[nodiscard]] constexpr std::int16_t fob_unpack_word(std::uint8_t ls, std::uint8_t ms) noexcept {
  const unsigned bits = ((ms & 0x7Fu) << 9) | ((ls & 0x7Fu) << 2);
  return static_cast<std::int16_t>(bits);  // modulo 2^16 (C++20): the sign comes from bit 15
}

/// The two bytes (LS first, bit 7 clear) that send `word`; its two low bits are lost.
[[nodiscard]] constexpr std::array<std::uint8_t, 2> fob_pack_word(std::int16_t word) noexcept {
  const auto bits = static_cast<std::uint16_t>(word);
  return {static_cast<std::uint8_t>((bits >> 2) & 0x7Fu), static_cast<std::uint8_t>((bits >> 9) & 0x7Fu)};
}

}  // namespace hybridtrack::devices
