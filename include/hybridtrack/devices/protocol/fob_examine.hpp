#pragma once
/// Flock of Birds EXAMINE VALUE replies (../shared/PROTOCOLS.md section 1): plain bytes,
/// not 7-bit packed, words LSB first, of a length fixed by the parameter. One decoder per
/// parameter, and `decode_fob_examine_reply` for a reply whose parameter is known only at
/// run time (a capture log, an emulator's script).
///
/// Every decoder fails with `Parse` on a reply of the wrong length (the message names the
/// parameter and both lengths) or on a value outside the parameter's domain (naming it).

#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <variant>
#include <vector>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/devices/protocol/fob_command.hpp"
#include "hybridtrack/devices/protocol/fob_protocol.hpp"

namespace hybridtrack::devices {

/// FBB addressing mode (parameter 19), set by the master bird's DIP switches.
enum class FobAddressMode : std::uint8_t {
  Normal = 0,         ///< addresses 1 to 14
  Expanded = 1,       ///< 1 to 30
  SuperExpanded = 3,  ///< 1 to 126
};

/// Highest FBB address of an addressing mode (14, 30, 126).
[[nodiscard]] constexpr unsigned fob_max_address(FobAddressMode mode) noexcept {
  return mode == FobAddressMode::Normal ? 14u : mode == FobAddressMode::Expanded ? 30u : 126u;
}

/// Reply bytes of EXAMINE VALUE `parameter`: STATUS, REVISION, CRYSTAL SPEED, POSITION
/// SCALING, FILTER, RATE COUNT, EXPANDED ERROR, HEMISPHERE, SERIAL # 2; ERROR CODE, FBB ADDR
/// MODE, GROUP MODE 1; MODEL ID 10; FBB SYSTEM STATUS one per address (14 normal, 30
/// expanded, 126 super-expanded). `InvalidArgument` for AUTOCONFIG, which is change only.
[[nodiscard]] Result<std::size_t> fob_examine_reply_bytes(FobParameter parameter,
                                                          FobAddressMode mode = FobAddressMode::Normal);

/// The status word (parameter 0), bit by bit.
struct FobStatus {
  std::uint16_t word = 0;            ///< as received
  bool master = false;               ///< bit 15: this bird is the master
  bool initialized = false;          ///< bit 14: initialised (AUTOCONFIG done)
  bool error = false;                ///< bit 13: an error has been detected
  bool running = false;              ///< bit 12: running (not asleep)
  bool host_sync = false;            ///< bit 11: HOST SYNC mode
  bool expanded_addressing = false;  ///< bit 10: expanded (or super-expanded) addressing
  bool crt_sync = false;             ///< bit 9: CRT SYNC mode
  bool no_sync = false;              ///< bit 8: no sync mode enabled
  bool factory_test = false;         ///< bit 7: factory test commands enabled
  bool xoff = false;                 ///< bit 6: XOFF received
  bool sleeping = false;             ///< bit 5: SLEEP mode
  /// Bits 4-1: the record format in force (1 POSITION ... 5 POSITION/MATRIX, 7 QUATERNION,
  /// 8 POSITION/QUATERNION); `nullopt` for the other codes (6 is factory use).
  std::optional<FobRecordFormat> format;
  bool streaming = false;  ///< bit 0: STREAM (else POINT)
};

/// Software revision (parameter 1): the first byte is the integer part, the second the
/// fraction in hundredths: bytes 03 3C are revision 3.60.
struct FobRevision {
  std::uint8_t major = 0;
  std::uint8_t minor = 0;  ///< hundredths
  /// For comparisons: major * 256 + minor (IGSTK's convention).
  [[nodiscard]] constexpr unsigned number() const noexcept { return major * 256u + minor; }
  friend constexpr bool operator==(const FobRevision&, const FobRevision&) = default;
};

/// A parameter whose value is one plain word: CRYSTAL SPEED (MHz), FILTER (bit flags),
/// RATE COUNT, SERIAL #.
struct FobWordValue {
  FobParameter parameter = FobParameter::CrystalSpeed;
  std::uint16_t value = 0;
};

/// ERROR CODE (parameter 10): the Bird's last error, 0 for none.
struct FobErrorCode {
  std::uint8_t code = 0;
};

/// EXPANDED ERROR (parameter 16): the error code and the byte that details it (the FBB
/// address or command concerned).
struct FobExpandedError {
  std::uint8_t code = 0;
  std::uint8_t detail = 0;
};

/// MODEL ID (parameter 15): the model text with the blank padding removed ("6DFOB").
struct FobModelId {
  std::string text;
};

/// GROUP MODE (parameter 35).
struct FobGroupMode {
  bool on = false;
};

/// One byte of FBB SYSTEM STATUS: what sits at one FBB address.
struct FobBusDevice {
  std::uint8_t bits = 0;                                                                    ///< as received
  [[nodiscard]] constexpr bool accessible() const noexcept { return (bits & 0x80u) != 0; }  ///< bit 7
  [[nodiscard]] constexpr bool running() const noexcept { return (bits & 0x40u) != 0; }     ///< bit 6
  [[nodiscard]] constexpr bool has_sensor() const noexcept { return (bits & 0x20u) != 0; }  ///< bit 5: a receiver
  [[nodiscard]] constexpr bool has_ert() const noexcept {
    return (bits & 0x10u) != 0;
  }  ///< bit 4: extended range transmitter
  /// Bits 3-0: transmitters 3..0 present (bit 0 alone: a standard range transmitter).
  [[nodiscard]] constexpr std::uint8_t transmitters() const noexcept { return bits & 0x0Fu; }
};

/// FBB SYSTEM STATUS (parameter 36): one entry per FBB address, from address 1.
struct FobSystemStatus {
  std::vector<FobBusDevice> devices;
  /// Number of addresses with a device that answers on the bus.
  [[nodiscard]] std::size_t accessible_count() const noexcept;
};

/// STATUS.
[[nodiscard]] Result<FobStatus> decode_fob_status(std::span<const std::uint8_t> reply);
/// REVISION.
[[nodiscard]] Result<FobRevision> decode_fob_revision(std::span<const std::uint8_t> reply);
/// POSITION SCALING: 0 is 36 in, 1 is 72 in; any other word fails, naming it.
[[nodiscard]] Result<FobPositionScale> decode_fob_position_scaling(std::span<const std::uint8_t> reply);
/// CRYSTAL SPEED, FILTER, RATE COUNT or SERIAL # (`InvalidArgument` for other parameters).
[[nodiscard]] Result<FobWordValue> decode_fob_word_value(FobParameter parameter, std::span<const std::uint8_t> reply);
/// ERROR CODE.
[[nodiscard]] Result<FobErrorCode> decode_fob_error_code(std::span<const std::uint8_t> reply);
/// EXPANDED ERROR.
[[nodiscard]] Result<FobExpandedError> decode_fob_expanded_error(std::span<const std::uint8_t> reply);
/// MODEL ID: 10 printable ASCII characters; trailing blanks and NULs removed.
[[nodiscard]] Result<FobModelId> decode_fob_model_id(std::span<const std::uint8_t> reply);
/// FBB ADDR MODE: 0, 1 or 3.
[[nodiscard]] Result<FobAddressMode> decode_fob_address_mode(std::span<const std::uint8_t> reply);
/// HEMISPHERE: the two bytes (axis, sign) of the table in `fob_command.hpp`.
[[nodiscard]] Result<FobHemisphere> decode_fob_hemisphere(std::span<const std::uint8_t> reply);
/// GROUP MODE: 0 or 1.
[[nodiscard]] Result<FobGroupMode> decode_fob_group_mode(std::span<const std::uint8_t> reply);
/// FBB SYSTEM STATUS of the addressing mode `mode`.
[[nodiscard]] Result<FobSystemStatus> decode_fob_system_status(std::span<const std::uint8_t> reply,
                                                               FobAddressMode mode = FobAddressMode::Normal);

/// Any decoded EXAMINE reply.
using FobExamineValue =
    std::variant<FobStatus, FobRevision, FobPositionScale, FobWordValue, FobErrorCode, FobExpandedError, FobModelId,
                 FobAddressMode, FobHemisphere, FobGroupMode, FobSystemStatus>;

/// Decodes the reply to EXAMINE VALUE `parameter` with the decoder of that parameter.
[[nodiscard]] Result<FobExamineValue> decode_fob_examine_reply(FobParameter parameter,
                                                               std::span<const std::uint8_t> reply,
                                                               FobAddressMode mode = FobAddressMode::Normal);

}  // namespace hybridtrack::devices
