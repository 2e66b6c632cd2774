#pragma once
/// An NDI Combined API device (Polaris or Aurora; Vega is a Polaris over TCP) answering a driver
/// byte for byte over any `Transport`, from the poses of an `EmulatorSource`. The wire format is
/// `ndi_protocol.hpp`; see ../shared/PROTOCOLS.md §2.
///
/// The device model:
///  - Power-up (and after a serial break, `RESET:`, or an unplug fault): 9600 baud, not
///    initialised, no handles (Polaris) or one occupied handle per source sensor, 0x01.. in
///    sensor order (Aurora: the wired coils). A break is answered with `RESET` at 9600.
///  - Modes: not initialised -> `INIT:` -> set-up -> `TSTART:` -> tracking -> `TSTOP:` -> set-up.
///    Set-up commands (PHSR, PHRQ, PVWR, PINIT, PENA, PHF, TSTART) before INIT: ERROR10;
///    INIT, COMM and the set-up commands while tracking, and BX / TX / TSTOP outside it: ERROR0C.
///  - Polaris tools appear through `PHRQ` + `PVWR`: a handle becomes occupied by its first PVWR
///    chunk (address 0) and is then bound to the lowest source sensor not yet bound (so the
///    k-th ROM loaded tracks sensor k); handles beyond the sensor count stay missing, and
///    sensors beyond the ROM count are not tracked. PVWR chunks must come at addresses 0, 64,
///    128, ... in order (else ERROR23); `PHF` frees a handle and its sensor.
///  - `COMM`: OKAY at the old rate, then the new one. On a serial transport the emulator keeps
///    the host's rate from the `LineEvent::Baud` events of a pty; while the two rates differ it
///    neither understands nor is understood (input is dropped, replies are lost), as on a real
///    line. TCP has no rate.
///  - Tracking replies list every initialised handle in ascending order: not enabled ->
///    DISABLED; enabled -> the bound sensor's sample at frame number floor(t / period), measured
///    once per frame at t = frame x period: Ok -> valid; OutOfVolume -> port status bit 0x40 and
///    valid with the pose under reply option 0x0800, else missing; Missing, Invalid or no
///    sensor -> missing. Port status 0x31 (occupied, initialised, enabled). The error value is
///    the sample's `device_quality` (0 when NaN; clamped to 9.9999 for TX). Options 0x0002,
///    0x0004, 0x0008 and 0x1000 are answered with no markers. TX fields are rounded to their
///    step (the shared encoder rounds; real devices may truncate).
///  - Bad CRC on a command: ERROR04; unknown command: ERROR01; wrong parameter count: ERROR07;
///    unknown handle: ERROR08; PENA priority not S/D/B: ERROR09; PINIT of an empty handle:
///    ERROR0D; PENA before PINIT: ERROR0E; other bad values: ERROR23. A line longer than 4 KiB
///    without CR: ERROR02. A pose the TX fields cannot hold (|t| > 9999.99 mm): ERROR1A.

#include <atomic>
#include <chrono>
#include <cstdint>
#include <functional>
#include <mutex>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/core/sample.hpp"
#include "hybridtrack/devices/protocol/ndi_protocol.hpp"
#include "hybridtrack/devices/transport/transport.hpp"
#include "hybridtrack/emulators/emulator.hpp"

namespace hybridtrack::devices {

/// Which device the emulator is.
enum class NdiDeviceKind : std::uint8_t {
  Polaris,  ///< optical: passive / wireless tools through PHRQ + PVWR (also Vega over TCP)
  Aurora,   ///< EM: wired sensor ports, handles 0x01.. from power-up
};

/// Lower-case name ("polaris", "aurora").
[[nodiscard]] std::string_view to_string(NdiDeviceKind kind) noexcept;

/// Settings of an `NdiEmulator`.
struct NdiEmulatorOptions {
  NdiDeviceKind kind = NdiDeviceKind::Polaris;
  /// The body of the VER reply; empty: a text naming the kind and "emulator", with the serial
  /// number line a real device gives (`NDI S/N: P9-00001`, Aurora `A9-00001`).
  std::string version;
  /// Called from the serving thread whenever a tracking reply is built: the source's samples
  /// (one per sensor, in sensor order, `sensor_id` = the handle the sensor is bound to, 0 when
  /// none) and the frame number the reply carries. It must not call into the emulator except
  /// `counts()`.
  std::function<void(std::span<const Sample>, std::uint32_t frame_number)> on_frame;
  /// Emulator time (s, non-decreasing) for frame numbers; empty: a steady clock started at
  /// construction. Fault windows always use the steady clock.
  std::function<double()> clock;
  /// True: the host's baud changes and breaks arrive as a pty's line events (a driver in this
  /// process). False: the host is another process, whose line changes a pty cannot carry; the
  /// host is taken to follow the device's rate (COMM just works) and breaks are not seen.
  bool line_events = true;
};

class NdiEmulator {
 public:
  /// `source` must outlive the emulator; `source.period_s()` > 0 (the frame period).
  NdiEmulator(EmulatorSource& source, NdiEmulatorOptions options);
  NdiEmulator(const NdiEmulator&) = delete;
  NdiEmulator& operator=(const NdiEmulator&) = delete;

  /// Answers commands from `transport` until `stop` is set (checked at least every 20 ms) or
  /// the transport fails, which is returned (`Io`: the other end closed, for a TCP client that
  /// left). Picks up the line events (break, baud) of a pty. One serving thread at a time.
  [[nodiscard]] Result<void> serve(Transport& transport, const std::atomic<bool>& stop);

  /// The reply bytes to one command line (CR optional) as `serve` would send them, without
  /// faults; empty when the device says nothing (an empty line). For tests of exact bytes.
  [[nodiscard]] std::string respond(std::string_view line);
  /// What the device does on a serial break: power-up state; returns the RESET reply.
  [[nodiscard]] std::string respond_to_break();

  /// Arms a fault (thread-safe): DropBytes (the next `count` outgoing bytes are not sent),
  /// BadCrc (the next `count` replies carry a wrong CRC: a text reply's last CRC digit, a BX
  /// frame's body CRC), Stall (no reply, commands and breaks ignored, for `duration`), Unplug
  /// (as Stall, then power-up; on a serial line RESET is sent at 9600), Garbage (`count` bytes
  /// of noise before the next reply). `InvalidArgument` for a zero count or a non-positive
  /// duration.
  [[nodiscard]] Result<void> inject(const EmulatorFault& fault);

  /// Makes an enabled handle disabled, as the device does when a wired tool is pulled out during
  /// tracking; tracking replies then say DISABLED for it until it is enabled again (PENA).
  /// `NotFound` naming the handle when there is no such handle.
  [[nodiscard]] Result<void> disable_port(std::uint8_t handle);

  /// Thread-safe snapshots.
  [[nodiscard]] EmulatorCounts counts() const;
  /// Line events seen on a pty (baud changes, breaks), oldest first.
  [[nodiscard]] std::vector<LineEvent> line_events() const;
  /// The device's current serial rate (bit/s).
  [[nodiscard]] int device_baud() const;
  /// The ROM bytes written to `handle` by PVWR (whole 64-byte chunks); empty when none.
  [[nodiscard]] std::vector<std::uint8_t> tool_definition(std::uint8_t handle) const;

 private:
  enum class Mode : std::uint8_t { NotInitialised, Setup, Tracking };
  struct Port {
    std::uint8_t handle = 0;
    bool occupied = false;
    bool initialised = false;
    bool enabled = false;
    std::optional<std::size_t> sensor;  ///< source sensor index bound to the handle
    std::vector<std::uint8_t> rom;      ///< PVWR data so far
  };
  using SteadyClock = std::chrono::steady_clock;

  // All private members below need `state_mutex_` held.
  void power_up();
  std::string process(std::string_view line);
  std::string error_reply(std::uint8_t code);
  std::string okay_reply();
  std::string tracking_reply(const NdiCommand& command, bool binary);
  std::string phsr_reply(const NdiCommand& command);
  std::string phrq_reply(const NdiCommand& command);
  std::string pvwr_reply(const NdiCommand& command);
  std::string pinit_reply(const NdiCommand& command);
  std::string pena_reply(const NdiCommand& command);
  std::string phf_reply(const NdiCommand& command);
  std::string comm_reply(const NdiCommand& command);
  Port* find_port(std::string_view hex_handle);
  void measure_frame(std::uint32_t frame);
  [[nodiscard]] double now_s() const;

  /// Sends a reply through the armed faults; needs `state_mutex_`.
  Result<void> send(Transport& transport, std::string reply);

  EmulatorSource& source_;
  NdiEmulatorOptions options_;
  double period_s_ = 0.0;
  SteadyClock::time_point t0_;

  mutable std::mutex state_mutex_;  ///< the device state below
  Mode mode_ = Mode::NotInitialised;
  std::vector<Port> ports_;  ///< ascending handles
  int device_baud_ = 9600;
  int host_baud_ = 9600;             ///< the host's rate as the line events say
  std::optional<int> pending_baud_;  ///< COMM's new rate, taken once its OKAY is out
  std::optional<std::uint32_t> measured_frame_;
  std::vector<Sample> samples_;  ///< the source's samples of `measured_frame_`
  std::vector<Sample> log_;      ///< the same with handles as sensor ids, for `on_frame`
  NdiTrackingReply reply_;

  mutable std::mutex fault_mutex_;  ///< faults, counts and the event log below
  std::size_t drop_left_ = 0;
  std::size_t bad_crc_left_ = 0;
  std::size_t garbage_left_ = 0;
  std::uint64_t noise_state_ = 0;  ///< Garbage's line noise
  SteadyClock::time_point silent_until_{};
  bool power_up_after_silence_ = false;
  EmulatorCounts counts_;
  std::vector<LineEvent> events_;
};

}  // namespace hybridtrack::devices
