#pragma once
/// A driver for NDI trackers that speak the Combined API: Polaris (optical) and Aurora (EM)
/// over RS-232, Vega over TCP. It implements the hooks of `Tracker`, which owns the state
/// machine; the wire format is `ndi_protocol.hpp` (see ../shared/PROTOCOLS.md §2).
///
/// Connect (serial): the line is set to 9600 baud (the rate after power-up or a break) and the
/// device probed with `INIT:`. OKAY: it is there. RESET (it just powered up): INIT again.
/// ERRORxx (typically 0C, still tracking from an earlier session): `TSTOP:`, then INIT again.
/// No reply or garbage (typically a device still at the rate of an earlier session): a serial
/// break, `RESET` at 9600 awaited, INIT again. Then `COMM` switches to the target rate: OKAY
/// arrives at the old rate, the host waits `comm_settle` and switches too, and `VER:0` checks
/// the link at the new rate. TCP (Vega): the same probe without break and COMM.
///
/// Configure: `PHSR:01` and `PHF` each handle to be freed (and the handles this driver loaded in
/// an earlier session, in case the device kept them); per tool definition `PHRQ` for a handle
/// and `PVWR` its ROM; `PHSR:02` and `PINIT` each; `PHSR:03` and `PENA` each (dynamic);
/// `PHSR:04` lists what is tracked. `sensor_ids()` = the handles: the PVWR-loaded ones in the
/// order of `tool_definitions`, then the others (wired tools, e.g. Aurora coils) ascending.
///
/// Read: `BX:oooo` (or `TX:oooo`) per frame, one `Sample` per handle in `sensor_ids()` order:
///  - valid handle: `Ok` (or `OutOfVolume` with reply option 0x0800 when the port status says
///    so) with the pose T_device_tool (mm), `device_quality` = the device's error value
///    (Polaris: RMS marker fit, mm; Aurora: its per-sensor error indicator) and, for `Ok` only,
///    `error_mm` = `NdiTrackerOptions::error_mm`. Without 0x0800 an out-of-volume tool is
///    reported missing by the device and arrives as `Missing`;
///  - missing handle: `Missing`; disabled or unoccupied: `Invalid`; a handle the reply does not
///    list at all: `Invalid` (the device said nothing about it, which is not "not seen");
///  - a reply repeating the last frame number is not a new measurement: the driver polls again
///    (every `duplicate_poll`) until a new frame comes or the read times out (then `false`, and
///    the base class reports `Missing`); a stale pose is never handed out again, also not after
///    a stop, start or reconnect (the last frame number is kept);
///  - a reply with a bad CRC, an ERRORxx reply, or bytes that are no reply: counted, logged
///    (the first of each kind and then every 100th), and the frame is one `Invalid` sample per
///    handle; the rest of the broken reply is discarded until the line is quiet (5 ms, 50 ms at
///    most); more than `max_bad_replies_in_a_row` of them in a row fail the read (Faulted);
///  - a RESET reply (the device lost power or was reset): the read fails at once (Faulted).
/// Once warm a read does not allocate (the command, the receive buffer and the decoded reply
/// are reused); only the error paths do.
///
/// Reconnect: from Faulted, `open()` closes the link, opens a new one through the factory and
/// runs the whole probe (break and RESET where needed) and configuration again.

#include <array>
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/core/sample.hpp"
#include "hybridtrack/devices/drivers/tracker.hpp"
#include "hybridtrack/devices/protocol/ndi_protocol.hpp"
#include "hybridtrack/devices/transport/transport.hpp"

namespace hybridtrack::devices {

/// Manufacturer RMS accuracies (mm) for `NdiTrackerOptions::error_mm`, from NDI's data sheets:
/// Polaris Spectra / Vicra in the pyramid volume 0.25 mm; Polaris Vega 0.12 mm; Aurora 6DOF
/// sensors in the planar field generator's cube volume 0.48 mm (its dome volume: 0.70 mm).
inline constexpr double kNdiPolarisRmsMm = 0.25;
inline constexpr double kNdiVegaRmsMm = 0.12;
inline constexpr double kNdiAuroraRmsMm = 0.48;

/// Settings of an `NdiTracker`.
struct NdiTrackerOptions {
  TrackerOptions tracker;  ///< name, device id, source (Optical for Polaris / Vega, Em for Aurora)
  /// Opens the link; called by every connect (`serial_port(path, 9600)` or `tcp_endpoint(host, 8765)`).
  TransportFactory transport;
  /// True: RS-232 (9600 after reset, serial break, COMM). False: TCP (no break, no COMM).
  bool serial = true;
  /// Serial rate to switch to with COMM after the probe (bit/s); 9600: no switch. Must have a
  /// COMM code and be settable on this host (`is_supported_baud`: not 14400 or 1228739).
  int baud = 115200;
  /// Tool definition (ROM) files of passive or wireless tools, loaded with PHRQ + PVWR in this
  /// order; each 1 .. 65536 bytes.
  std::vector<std::vector<std::uint8_t>> tool_definitions;
  bool binary = true;  ///< true: BX replies; false: TX (text)
  /// Reply option of BX / TX; must include 0x0001 (transformations). 0x0801 also reports the
  /// poses of out-of-volume tools (as `OutOfVolume`).
  std::uint16_t reply_option = ndi_reply_option::kTransforms;
  /// `Sample::error_mm` of `Ok` samples: the device's RMS accuracy (mm, finite, > 0), e.g.
  /// `kNdiPolarisRmsMm`, `kNdiAuroraRmsMm`. No default: it depends on the device and volume.
  double error_mm = std::numeric_limits<double>::quiet_NaN();
  /// Device frame rate (Hz) to turn frame numbers into `Sample::time.device_s` (frame / rate);
  /// 0: unknown, the device time is left to the host clock.
  double frame_rate_hz = 0.0;
  std::chrono::milliseconds reply_timeout{1000};  ///< longest wait for a set-up reply (> 0)
  std::chrono::milliseconds comm_settle{100};     ///< wait after COMM's OKAY before switching (>= 0)
  std::chrono::milliseconds break_duration{250};  ///< serial break length (> 0)
  std::chrono::milliseconds reset_timeout{5000};  ///< longest wait for RESET after a break (> 0)
  std::chrono::milliseconds duplicate_poll{2};    ///< pause before asking again for a new frame (>= 0)
  /// Bad replies (bad CRC, ERRORxx, garbage) tolerated in a row; one more fails the read.
  std::size_t max_bad_replies_in_a_row = 5;
};

/// What an `NdiTracker` has seen since it was created.
struct NdiTrackerCounts {
  std::size_t commands = 0;          ///< commands sent (set-up and tracking)
  std::size_t replies = 0;           ///< tracking replies decoded (new or duplicate frames)
  std::size_t frames = 0;            ///< frames handed out with the device's data
  std::size_t duplicate_frames = 0;  ///< replies that repeated the last frame number (polled again)
  std::size_t frame_gaps = 0;        ///< frame numbers skipped between consecutive frames
  std::size_t bad_crc = 0;           ///< replies whose CRC (text, BX header or body) was wrong
  std::size_t error_replies = 0;     ///< ERRORxx replies to tracking commands
  /// ERRORxx replies to tracking commands by code (index = xx).
  std::array<std::size_t, 256> error_codes{};
  std::size_t garbage = 0;      ///< replies that are no frame and no reply of the device
  std::size_t timeouts = 0;     ///< tracking reads that ended without a new frame
  std::size_t stray_bytes = 0;  ///< bytes found waiting before a command (discarded)
  std::size_t connects = 0;     ///< successful probes
  std::size_t reconnects = 0;   ///< connects after the first
  std::size_t breaks = 0;       ///< serial breaks sent
  std::size_t resets = 0;       ///< RESET replies seen (power-up, break)
};

class NdiTracker final : public Tracker {
 public:
  /// Validates `options`; errors name the value ("NDI baud 14400 has a COMM code but cannot be
  /// set on this host"). Opens nothing.
  [[nodiscard]] static Result<std::unique_ptr<NdiTracker>> create(NdiTrackerOptions options);

  ~NdiTracker() override;

  /// Port handles of a frame, in frame order (see the file comment); empty until configured.
  [[nodiscard]] std::span<const std::uint32_t> sensor_ids() const override { return sensor_ids_; }
  /// From the `VER 0` reply (`parse_ndi_version`).
  [[nodiscard]] DeviceIdentity identity() const override;

  [[nodiscard]] const NdiTrackerCounts& counts() const noexcept { return counts_; }
  /// Frame number of the last frame handed out (the newest of its handles); none before one.
  [[nodiscard]] std::optional<std::uint32_t> last_frame_number() const noexcept { return last_frame_; }
  /// The reply to `VER:0` of the last connect (version text, line feeds kept).
  [[nodiscard]] const std::string& version() const noexcept { return version_; }
  [[nodiscard]] const NdiTrackerOptions& ndi_options() const noexcept { return options_; }

 protected:
  Result<void> do_connect() override;
  Result<void> do_configure() override;
  Result<void> do_start() override;
  Result<void> do_stop() override;
  void do_close() override;
  Result<bool> do_read(std::vector<Sample>& out, std::chrono::milliseconds timeout) override;

 private:
  using Clock = std::chrono::steady_clock;

  /// What came back for a command.
  enum class Got : std::uint8_t {
    Reply,      ///< a complete reply: `rx_[0, reply_size_)`
    Timeout,    ///< nothing complete before the deadline
    BadHeader,  ///< a BX header whose CRC is wrong (its length cannot be trusted)
    Garbage,    ///< bytes that cannot be framed (a BX2 start, or a full buffer without a reply)
  };

  explicit NdiTracker(NdiTrackerOptions options);

  Result<Got> exchange(std::span<const std::uint8_t> command, Clock::time_point deadline);
  Result<Got> receive(Clock::time_point deadline);
  Result<NdiReply> ask(std::string_view command);
  Result<void> ask_okay(std::string_view command);
  Result<std::string> ask_data(std::string_view command);
  Result<std::vector<NdiHandleInfo>> ask_phsr(std::uint8_t option);
  Result<void> probe();
  Result<void> probe_after_break();
  Result<void> switch_baud();
  Result<bool> bad_reply(std::vector<Sample>& out, std::string_view kind, std::size_t count, std::string reason);
  void emit_invalid(std::vector<Sample>& out) const;
  [[nodiscard]] std::span<const std::uint8_t> reply_bytes() const { return {rx_.data(), reply_size_}; }
  [[nodiscard]] std::string where(std::string_view command) const;

  NdiTrackerOptions options_;
  std::unique_ptr<Transport> transport_;
  std::vector<std::uint32_t> sensor_ids_;
  std::vector<std::uint8_t> loaded_handles_;  ///< PVWR-loaded handles of the current session
  std::string tracking_command_;              ///< "BX:0001" + CRC + CR, built once
  std::vector<std::uint8_t> rx_;              ///< receive buffer (fixed size, one BX frame at most)
  std::size_t rx_size_ = 0;
  std::size_t reply_size_ = 0;
  NdiTrackingReply reply_;  ///< decoded tracking reply, reused
  NdiTrackerCounts counts_;
  std::optional<std::uint32_t> last_frame_;
  std::size_t bad_in_a_row_ = 0;
  std::string version_;
  bool tracking_ = false;
  bool ever_connected_ = false;
};

}  // namespace hybridtrack::devices
