#pragma once
/// The NDI Combined API (Polaris optical, Aurora EM, Vega over TCP): commands, reply framing
/// and the tracking replies TX / BX / GX, decoded into plain values and into `Sample`s, and
/// encoded again for an emulator. See ../shared/PROTOCOLS.md §2.
///
/// Framing. A command is `NAME:parameters` + CRC (4 upper-case hex digits) + CR; hosts of the
/// older API also send `NAME parameters` + CR without a CRC. A text reply is its body + CRC + CR;
/// the CRC (CRC-16/ARC) covers every byte before it. The binary BX reply carries its own two
/// CRCs (header and body) instead.
///
/// Reply options (the 4-hex parameter of TX / BX, `ndi_reply_option`) select what each handle
/// reports, in this order: 0x0001 transformation, port status and frame number; 0x0002 tool
/// and marker information; 0x0004 one stray active marker; 0x0008 the markers of the tool;
/// after all handles 0x1000 the passive stray markers; 0x0800 adds the transformations that
/// are normally not reported (out of volume). DISABLED (or UNOCCUPIED) ends a handle's entry.
///
/// Nothing here blocks or owns a port: these are pure functions over bytes. Decoders never
/// throw and never read out of bounds; every malformed input is an `Error` (code `Parse`, or
/// `InvalidArgument` for values an encoder cannot represent) whose message names the value.

#include <array>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/core/sample.hpp"

namespace hybridtrack::devices {

// ---------------------------------------------------------------------------------------------
// CRC

/// CRC-16/ARC as the Combined API uses it: polynomial 0x8005 reflected (0xA001), initial value
/// 0, no final XOR. `ndi_crc16("123456789") == 0xBB3D`, `ndi_crc16("OKAY") == 0xA896`.
[[nodiscard]] std::uint16_t ndi_crc16(std::span<const std::uint8_t> bytes) noexcept;
/// The same over the bytes of a text.
[[nodiscard]] std::uint16_t ndi_crc16(std::string_view text) noexcept;

// ---------------------------------------------------------------------------------------------
// Commands

/// How a command is written on the wire.
enum class NdiCommandStyle : std::uint8_t {
  Crc,    ///< `NAME:parameters` + CRC + CR (the Combined API)
  Space,  ///< `NAME parameters` + CR, no CRC (older hosts: `COMM 40000`, `INIT `)
};

/// One command as read from a log or a host.
struct NdiCommand {
  std::string name;        ///< "TX", "COMM", "PHSR"
  std::string parameters;  ///< everything between the separator and the CRC ("0801"; may be empty)
  NdiCommandStyle style = NdiCommandStyle::Crc;
  std::optional<std::uint16_t> crc;  ///< the CRC it was sent with (checked); none in `Space` style
};

/// The command's bytes: `NAME:parameters` + CRC + CR, or in `Space` style `NAME parameters` + CR
/// (`NAME` + CR when there are no parameters). `format_ndi_command("BX", "0801")` is
/// "BX:080100EC\r". `name` must be upper-case letters and digits and `parameters` printable
/// ASCII (a programming error otherwise; checked by assertion).
[[nodiscard]] std::string format_ndi_command(std::string_view name, std::string_view parameters = {},
                                             NdiCommandStyle style = NdiCommandStyle::Crc);

/// Reads one command in either style; a trailing CR is optional (logs often drop it) and
/// trailing spaces of a `Space`-style command are dropped. Fails (`Parse`) on an empty text, a
/// name that is not upper-case letters and digits, a `Crc`-style command shorter than its CRC,
/// or a CRC that does not match ("command 'TX:0801' CRC 0x1234 != computed 0xC19B").
[[nodiscard]] Result<NdiCommand> parse_ndi_command(std::string_view text);

/// Reply option bits of TX, BX (and GX, which only knows 0x0001 here).
namespace ndi_reply_option {
inline constexpr std::uint16_t kTransforms = 0x0001;     ///< pose, error, port status, frame
inline constexpr std::uint16_t kToolInfo = 0x0002;       ///< tool information + 20 marker states
inline constexpr std::uint16_t kActiveStray = 0x0004;    ///< one stray active marker per handle
inline constexpr std::uint16_t kToolMarkers = 0x0008;    ///< 3D positions of the tool's markers
inline constexpr std::uint16_t kAllTransforms = 0x0800;  ///< also transforms normally not reported
inline constexpr std::uint16_t kPassiveStrays = 0x1000;  ///< passive stray markers (Polaris)
inline constexpr std::uint16_t kSupported = 0x180F;      ///< every bit the decoders here know
}  // namespace ndi_reply_option

/// The reply option of a TX / BX / GX command: its 4 hex parameter digits, 0x0001 when it has
/// none. Fails on other parameters or on bits outside `ndi_reply_option::kSupported`.
[[nodiscard]] Result<std::uint16_t> ndi_reply_option_of(const NdiCommand& command);

/// Serial settings of `COMM:<baud><data><parity><stop><handshake>`.
enum class NdiParity : std::uint8_t { None, Odd, Even };
struct NdiCommSettings {
  std::uint32_t baud = 9600;
  std::uint8_t data_bits = 8;  ///< 8 or 7
  NdiParity parity = NdiParity::None;
  std::uint8_t stop_bits = 1;  ///< 1 or 2
  bool handshake = false;      ///< RTS/CTS
};

/// The COMM baud digit of a rate: 9600 '0', 14400 '1', 19200 '2', 38400 '3', 57600 '4',
/// 115200 '5', 921600 '6', 1228739 '7', 230400 'A'. Fails (`InvalidArgument`) for other rates.
[[nodiscard]] Result<char> ndi_baud_code(std::uint32_t baud);
/// The rate of a COMM baud digit (upper or lower case); fails (`Parse`) for other characters.
[[nodiscard]] Result<std::uint32_t> ndi_baud_rate(char code);
/// The 5 COMM parameter digits ("50000" = 115200 8N1, no handshake); fails like `ndi_baud_code`
/// or on 9 data bits and the like.
[[nodiscard]] Result<std::string> format_comm_parameters(const NdiCommSettings& settings);
/// Reads the 5 COMM parameter digits; fails (`Parse`) naming the digit that is wrong.
[[nodiscard]] Result<NdiCommSettings> parse_comm_parameters(std::string_view parameters);

/// How an enabled tool is tracked (PENA).
enum class NdiToolPriority : std::uint8_t {
  Static,     ///< 'S'
  Dynamic,    ///< 'D'
  ButtonBox,  ///< 'B'
};

/// `PINIT:hh` with CRC and CR: initialise a port handle.
[[nodiscard]] std::string ndi_pinit_command(std::uint8_t handle);
/// `PENA:hh{S|D|B}` with CRC and CR: enable a port handle for tracking.
[[nodiscard]] std::string ndi_pena_command(std::uint8_t handle, NdiToolPriority priority);
/// `PHF:hh` with CRC and CR: free a port handle.
[[nodiscard]] std::string ndi_phf_command(std::uint8_t handle);
/// `PHSR:oo` with CRC and CR: list handles (00 all, 01 to be freed, 02 not initialised,
/// 03 not enabled, 04 enabled).
[[nodiscard]] std::string ndi_phsr_command(std::uint8_t option);
/// `TX:oooo` / `BX:oooo` with CRC and CR.
[[nodiscard]] std::string ndi_tx_command(std::uint16_t reply_option);
[[nodiscard]] std::string ndi_bx_command(std::uint16_t reply_option);

/// Fields of `PHRQ` (request a port handle); '*' means "any".
struct NdiPhrqRequest {
  std::string hardware_device = "********";  ///< 8 characters
  char system_type = '*';
  char tool_type = '*';           ///< '0'..'9' wired ports, '*' any; wireless tools are requested by port
  std::string port = "**";        ///< 2 characters ("0A" for a wireless tool on Polaris)
  std::string dummy_tool = "**";  ///< 2 characters
};
/// `PHRQ:<8><1><1><2><2>` with CRC and CR; fails (`InvalidArgument`) on a field of the wrong
/// length or with characters outside printable ASCII.
[[nodiscard]] Result<std::string> ndi_phrq_command(const NdiPhrqRequest& request);

/// Bytes one PVWR command writes.
inline constexpr std::size_t kNdiPvwrChunkBytes = 64;

/// The PVWR commands that load a tool definition (ROM) file into a port handle: one per 64-byte
/// chunk, `PVWR:hh` + 4-hex start address + 128 hex digits, the last chunk padded with zeros.
/// Fails (`InvalidArgument`) on an empty file or one larger than 64 KiB.
[[nodiscard]] Result<std::vector<std::string>> ndi_pvwr_commands(std::uint8_t handle,
                                                                 std::span<const std::uint8_t> tool_definition);

/// One PVWR command's parameters, decoded.
struct NdiPvwrChunk {
  std::uint8_t handle = 0;
  std::uint16_t address = 0;
  std::array<std::uint8_t, kNdiPvwrChunkBytes> bytes{};
};
/// Reads PVWR parameters (`hh` `aaaa` + 128 hex digits); fails (`Parse`) naming the field.
[[nodiscard]] Result<NdiPvwrChunk> parse_pvwr_parameters(std::string_view parameters);

// ---------------------------------------------------------------------------------------------
// Text replies

/// What a text reply says.
enum class NdiReplyKind : std::uint8_t {
  Data,     ///< any other body (PHSR list, TX data, VER text...)
  Okay,     ///< `OKAY`
  Reset,    ///< `RESET` (after power-up or a serial break)
  Error,    ///< `ERRORxx`
  Warning,  ///< `WARNINGxx` (the command was carried out)
};

/// A text reply with its CRC checked and removed.
struct NdiReply {
  NdiReplyKind kind = NdiReplyKind::Data;
  std::string body;       ///< the text before the CRC, line feeds kept
  std::uint8_t code = 0;  ///< the xx of ERRORxx / WARNINGxx, else 0
  std::uint16_t crc = 0;  ///< as received (equal to the computed one)
};

/// Frames a text reply: `text` must end with CR, the 4 characters before it are the CRC of
/// everything before them, and the body holds only printable ASCII and line feeds. Fails
/// (`Parse`) naming what is wrong: "reply CRC 0x1234 != computed 0xA896 (body 'OKAY')",
/// a missing CR, a body shorter than the CRC, a control byte at a given offset.
[[nodiscard]] Result<NdiReply> parse_ndi_reply(std::string_view text);

/// A reply's bytes: `body` + CRC + CR (for an emulator).
[[nodiscard]] std::string format_ndi_reply(std::string_view body);

/// What an ERRORxx code means ("invalid CRC calculated for command" for 0x04); "unknown error
/// code" for codes outside the table (0x01..0x25).
[[nodiscard]] std::string_view ndi_error_description(std::uint8_t code) noexcept;

/// The `Error` to report for an ERRORxx reply: "device replied ERROR13 (unable to initialise
/// the tool in its port)"; for any other reply a message naming its body.
[[nodiscard]] Error ndi_reply_error(const NdiReply& reply);

/// Succeeds for `OKAY` (and `WARNINGxx`, which the device carried out); fails with
/// `ndi_reply_error` otherwise.
[[nodiscard]] Result<void> expect_ndi_okay(std::string_view text);

/// Length of the first complete reply at the start of a received byte stream: a BX frame
/// (start bytes C4 A5, header length + 8 bytes) or a text reply up to and including its CR.
/// `nullopt` while more bytes are needed. Fails (`Parse`) on a BX header whose CRC is wrong (the
/// length it announces cannot be trusted) and on a BX2 start (C8 A5), which is not framed here.
[[nodiscard]] Result<std::optional<std::size_t>> ndi_reply_extent(std::span<const std::uint8_t> stream);

/// One entry of a PHSR reply.
struct NdiHandleInfo {
  std::uint8_t handle = 0;
  std::uint16_t status = 0;  ///< 3 hex digits: 0x01 occupied, 0x10 initialised, 0x20 enabled, ...
};
/// Decodes a PHSR reply (2 hex count, then per handle 2 hex handle + 3 hex status). Fails on an
/// ERRORxx reply (`ndi_reply_error`), a bad frame, or a length other than 2 + 5 x count.
[[nodiscard]] Result<std::vector<NdiHandleInfo>> decode_phsr_reply(std::string_view text);
/// Decodes a PHRQ reply (the 2 hex digits of the new handle).
[[nodiscard]] Result<std::uint8_t> decode_phrq_reply(std::string_view text);

// ---------------------------------------------------------------------------------------------
// Tracking replies (TX, BX, GX)

/// Port status bits (32 bits in TX / BX, the low 8 in GX).
namespace ndi_port_status {
inline constexpr std::uint32_t kToolInPort = 0x01;
inline constexpr std::uint32_t kSwitch1 = 0x02;
inline constexpr std::uint32_t kSwitch2 = 0x04;
inline constexpr std::uint32_t kSwitch3 = 0x08;
inline constexpr std::uint32_t kInitialized = 0x10;
inline constexpr std::uint32_t kEnabled = 0x20;
inline constexpr std::uint32_t kOutOfVolume = 0x40;
inline constexpr std::uint32_t kPartiallyOutOfVolume = 0x80;
}  // namespace ndi_port_status

/// Start bytes of binary replies as they arrive: the 16-bit words 0xA5C4 (BX) and 0xA5C8
/// (BX2), little-endian.
namespace ndi_binary_start {
inline constexpr std::uint8_t kBx = 0xC4;      ///< first byte of a BX reply
inline constexpr std::uint8_t kBx2 = 0xC8;     ///< first byte of a BX2 reply
inline constexpr std::uint8_t kSecond = 0xA5;  ///< second byte of both
}  // namespace ndi_binary_start

/// Baud rate of the serial port after power-up or a serial break.
inline constexpr int kNdiResetBaud = 9600;

/// The state of one handle in a tracking reply.
enum class NdiHandleStatus : std::uint8_t {
  Valid,        ///< a transformation follows (BX 0x01)
  Missing,      ///< tool not seen; port status and frame number still follow (BX 0x02)
  Disabled,     ///< nothing follows (BX 0x04)
  Unoccupied,   ///< TX `UNOCCUPIED`: nothing follows (no BX code)
  NotReported,  ///< TX without option 0x0001 says nothing about the state
};

/// Lower-case name ("valid", "missing", "disabled", "unoccupied", "not reported").
[[nodiscard]] std::string_view to_string(NdiHandleStatus status) noexcept;

/// A marker position (mm, in the device frame).
struct NdiMarker {
  std::array<double, 3> p_mm{};
  bool out_of_volume = false;
};

/// Option 0x0004: one stray active marker wired to the handle.
struct NdiActiveStray {
  std::uint8_t status = 0;                    ///< 0x00 none defined, 0x01 valid, 0x02 missing, 0x08 out of volume
  std::optional<std::array<double, 3>> p_mm;  ///< present when valid (or out of volume with 0x0800)
};

/// Option 0x0002: the tool information byte and the state of markers A..T (0 missing, 1 off
/// angle, 2 above the 3D error limit, 3 used, 4 used but out of volume, 5 outside the
/// characterised volume).
struct NdiToolInfo {
  std::uint8_t tool = 0;
  std::array<std::uint8_t, 20> markers{};  ///< [0] is marker A; each 0..15
};

/// One handle of a TX / BX / GX reply.
struct NdiHandleReport {
  std::uint8_t handle = 0;  ///< the port handle (GX: the port number 1..3)
  NdiHandleStatus status = NdiHandleStatus::Missing;
  /// True when the reply carried the transformation below (status Valid with option 0x0001;
  /// a BX reply without 0x0001 says "valid" with no pose). Set by the decoders; the encoders
  /// go by the status and the option instead.
  bool has_pose = false;
  std::array<double, 4> q{1.0, 0.0, 0.0, 0.0};  ///< q0 qx qy qz of R_device_tool, when `has_pose`
  std::array<double, 3> t_mm{};                 ///< translation of the tool in the device frame (mm), when `has_pose`
  double error = 0.0;  ///< the device's error value, when `has_pose` (Polaris: RMS fit, mm; Aurora: its indicator)
  /// `ndi_port_status` bits; 0 where the reply gives none (TX / BX: Disabled, Unoccupied,
  /// NotReported; GX reports every port's).
  std::uint32_t port_status = 0;
  std::uint32_t frame_number = 0;              ///< 0 when not reported (and always in GX)
  std::optional<NdiToolInfo> tool_info;        ///< option 0x0002
  std::optional<NdiActiveStray> active_stray;  ///< option 0x0004
  std::vector<NdiMarker> tool_markers;         ///< option 0x0008
};

/// A whole TX / BX / GX reply.
struct NdiTrackingReply {
  std::vector<NdiHandleReport> handles;   ///< in reply order
  std::vector<NdiMarker> passive_strays;  ///< option 0x1000
  std::uint16_t system_status = 0;        ///< 4 hex digits (TX) / u16 (BX) / 2 hex digits (GX)
};

/// Decodes a TX reply (framed text: body + CRC + CR) sent for `reply_option`. Per handle: 2 hex
/// handle, then with 0x0001 `MISSING` / `DISABLED` / `UNOCCUPIED` or the transformation
/// (q0 qx qy qz as sign + 5 digits x 1e-4, tx ty tz as sign + 6 digits x 0.01 mm, error as
/// sign + 5 digits x 1e-4), 8 hex port status and 8 hex frame number (not after DISABLED);
/// then the other options' fields; a line feed. The reply starts with the 2 hex handle count and
/// ends with 4 hex system status. Fails on ERRORxx, a bad frame or any field that does not
/// parse: "TX handle 0A: quaternion field '+1O000' is not a number".
[[nodiscard]] Result<NdiTrackingReply> decode_tx_reply(std::string_view text, std::uint16_t reply_option);
/// The same into `out`, reusing its storage (no allocation once it has grown to the reply's
/// size). On failure `out` holds no usable data (its handles are cleared).
[[nodiscard]] Result<void> decode_tx_reply(std::string_view text, std::uint16_t reply_option, NdiTrackingReply& out);
/// Encodes a TX reply, framed (for an emulator). Fails (`InvalidArgument`) on a value the field
/// cannot hold (|q| > 9.9999, |t| > 9999.99 mm, NaN, more than 255 handles) or a status that
/// the option cannot express (`NotReported` with 0x0001, a state without 0x0001).
[[nodiscard]] Result<std::string> encode_tx_reply(const NdiTrackingReply& reply, std::uint16_t reply_option);

/// Decodes a binary BX reply (little-endian): start 0xA5C4, body length N (u16), header CRC
/// (u16, over the 4 bytes before it); the body: handle count (u8), per handle handle (u8),
/// status (u8), with 0x0001 unless disabled the floats Q0 Qx Qy Qz Tx Ty Tz Error (when valid)
/// and port status (u32) and frame number (u32), then the other options' fields; after the
/// handles system status (u16); then the body CRC (u16). N + 8 bytes in all. An ERRORxx text
/// reply in its place fails with `ndi_reply_error`. Errors name the value: "BX header CRC
/// 0x1234 != computed 0x233b".
[[nodiscard]] Result<NdiTrackingReply> decode_bx_reply(std::span<const std::uint8_t> frame, std::uint16_t reply_option);
/// The same into `out`, reusing its storage.
[[nodiscard]] Result<void> decode_bx_reply(std::span<const std::uint8_t> frame, std::uint16_t reply_option,
                                           NdiTrackingReply& out);
/// Encodes a BX reply (for an emulator). Fails (`InvalidArgument`) on a body longer than 65535
/// bytes, more than 255 handles or markers, an `Unoccupied` / `NotReported` handle with 0x0001.
[[nodiscard]] Result<std::vector<std::uint8_t>> encode_bx_reply(const NdiTrackingReply& reply,
                                                                std::uint16_t reply_option);

/// Decodes the older GX reply for reply option 0x0001 (the only one supported): three lines,
/// one per port 1..3, each `MISSING`, `DISABLED`, `UNOCCUPIED` or a transformation as in TX
/// (without port status and frame number), then 8 hex status (2 hex system status and the 2 hex
/// port status of ports 3, 2, 1) and an optional line feed. Handles are the port numbers 1..3.
[[nodiscard]] Result<NdiTrackingReply> decode_gx_reply(std::string_view text, std::uint16_t reply_option = 0x0001);

/// Largest |‖q‖ - 1| a reported quaternion may have to become a pose (text fields have 1e-4
/// resolution; the devices truncate, so a unit quaternion reads up to ~2e-4 off).
inline constexpr double kNdiQuaternionTolerance = 2e-3;

/// One handle as the project's `Sample`: pose T_device_tool from the quaternion and the
/// translation (mm); status Ok for a valid handle with its pose, OutOfVolume when its port
/// status has the out-of-volume or partially-out-of-volume bit, Missing for a missing handle,
/// Invalid for disabled / unoccupied / not reported ones, for a valid one without a pose
/// (`has_pose` false), and for a quaternion whose norm is more than `kNdiQuaternionTolerance`
/// off 1 or any value that is not finite. `device_quality` = the error value
/// (NaN unless valid); `error_mm` stays +Inf; `sensor_id` = the handle. The pose is the
/// identity unless the status is Ok or OutOfVolume.
[[nodiscard]] Sample ndi_handle_sample(const NdiHandleReport& report, Source source, std::uint32_t device_id,
                                       Timestamps time);

}  // namespace hybridtrack::devices
