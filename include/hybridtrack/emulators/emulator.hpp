#pragma once
/// What the device emulators (`fob_emulator.hpp`, `ndi_emulator.hpp`) share: the source of the
/// poses they report, and the faults a test (or `hybridtrack emulate --fault`) can ask for.
///
/// An emulator answers a driver byte for byte over a `Transport` (a pty's device side, or a
/// TCP connection) from an `EmulatorSource`: the simulated world in `hybridtrack emulate`, a
/// scripted source in tests.

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/core/sample.hpp"

namespace hybridtrack::devices {

/// The poses an emulated device measures. Called from the emulator's serving thread only.
class EmulatorSource {
 public:
  virtual ~EmulatorSource() = default;
  /// Number of sensors (FOB: birds, addresses 1..N; NDI: tools, in port-handle order). Fixed.
  [[nodiscard]] virtual std::size_t sensor_count() const = 0;
  /// Time between two measurements of the device (s, > 0).
  [[nodiscard]] virtual double period_s() const = 0;
  /// The measurement at emulator time `t_s` (s since the emulator started, non-decreasing
  /// between calls): `out` resized to `sensor_count()`, entry k for sensor k, with pose
  /// T_device_sensor (mm), status (Ok, Missing, OutOfVolume or Invalid) and
  /// `device_quality` (NDI's error value; NaN when none). Other fields are ignored.
  virtual void measure(double t_s, std::vector<Sample>& out) = 0;
};

/// A fault an emulator can be told to inject.
enum class EmulatorFaultKind : std::uint8_t {
  DropBytes,  ///< the next `count` bytes the emulator would send are not sent
  BadCrc,     ///< NDI: the next `count` replies carry a wrong CRC (FOB: refused, it has none)
  Stall,      ///< the device says nothing (and ignores commands) for `duration`
  Unplug,     ///< as Stall, and afterwards the device is as after power-up (reset, defaults)
  Garbage,    ///< `count` bytes of line noise go out before the next reply or record
};

/// "drop-bytes", "bad-crc", "stall", "unplug", "garbage".
[[nodiscard]] std::string_view to_string(EmulatorFaultKind kind) noexcept;

/// Line noise for the Garbage fault: `count` bytes from `state` (xorshift; every byte value,
/// CR and the FOB phasing bit included), advancing it.
void append_line_noise(std::string& out, std::size_t count, std::uint64_t& state);

struct EmulatorFault {
  EmulatorFaultKind kind = EmulatorFaultKind::DropBytes;
  std::size_t count = 1;                           ///< DropBytes, Garbage: bytes; BadCrc: replies
  std::chrono::milliseconds duration{1000};        ///< Stall, Unplug
};

/// Parses "KIND[:N]" as given to `hybridtrack emulate --fault`, where N is a count for
/// drop-bytes, bad-crc and garbage (default 1) and milliseconds for stall and unplug (default 1000):
/// "drop-bytes:5", "bad-crc", "stall:2000". `InvalidArgument` naming the text otherwise.
[[nodiscard]] Result<EmulatorFault> parse_emulator_fault(std::string_view text);

/// What an emulator has done so far.
struct EmulatorCounts {
  std::size_t commands = 0;         ///< commands understood and answered
  std::size_t bad_commands = 0;     ///< commands refused (unknown, bad CRC, bad parameters)
  std::size_t frames = 0;           ///< measurements sent (one per sensor set)
  std::size_t bytes_sent = 0;
  std::size_t bytes_dropped = 0;    ///< by DropBytes
  std::size_t corrupted_replies = 0;  ///< by BadCrc
  std::size_t garbage_bytes = 0;    ///< sent by Garbage (also in `bytes_sent`)
  std::size_t resets = 0;           ///< resets (RTS, break, RESET command, unplug)
};

}  // namespace hybridtrack::devices
